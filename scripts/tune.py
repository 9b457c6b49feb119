"""A tuning study: python scripts/tune.py -m +tuning=vt|ekf [variant=noise_free] (docs/tuning.md)

Without -m: one trial with the config's constants (the objective of the shipped values)."""

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")  # tiny matrices: BLAS threads only add sync cost

import hydra

from rotorwind.tasks.common import output_dir, report_errors, setup_torch


@hydra.main(version_base=None, config_path="pkg://rotorwind.conf", config_name="tune")
@report_errors
def main(cfg):
    from hydra.core.hydra_config import HydraConfig
    from omegaconf import OmegaConf

    from rotorwind.tuning.trial import run_trial

    setup_torch()
    space = HydraConfig.get().sweeper.get("params") or {}  # the sampler's keys (a study)
    chosen = {key: OmegaConf.select(cfg, key) for key in space}
    rec = run_trial(cfg, output_dir(), chosen)
    print(f"{rec['study']}: objective {rec['objective_mps']:.4f} m/s ({rec['wall_time_s']:.1f} s)")
    return rec["objective_mps"]


if __name__ == "__main__":
    main()
