"""Verify exported networks against the analytic models; exit 1 if any misses the target.

python scripts/verify_surrogates.py                    # the shipped checkpoints/
python scripts/verify_surrogates.py checkpoints=runs/train/X/export
"""

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")  # tiny matrices: BLAS threads only add sync cost

import sys

import hydra
from hydra.core.hydra_config import HydraConfig
from omegaconf import DictConfig

from rotorwind.surrogate.verify import format_table, verify


@hydra.main(version_base="1.3", config_path="pkg://rotorwind.conf", config_name="verify")
def main(cfg: DictConfig) -> None:
    report = verify(cfg, run_dir=HydraConfig.get().runtime.output_dir)
    print(
        f"checkpoints: {report['checkpoints']}  (vehicle {report['vehicle_digest']}, "
        f"{report['n_samples_per_box']} random points + {report['grid_points_per_axis']}^2 grid "
        f"per box)"
    )
    print(format_table(report["coefficients"]))
    print(f"derivatives match the analytic model: {report['derivatives_ok']}")
    print("operating-point schedule against direct trims between its nodes (and in sideslip):")
    print(format_table(report["schedule"]))
    print(f"verify.json: {report['path']}")
    print("PASSED" if report["passed"] else f"FAILED: some network misses {report['target_pct']} %")
    if not report["passed"]:
        sys.exit(1)


if __name__ == "__main__":
    main()
