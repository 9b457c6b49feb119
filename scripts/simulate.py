"""Simulate one case: python scripts/simulate.py case=case3 hydra.run.dir=DIR"""

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")  # tiny matrices: BLAS threads only add sync cost

import hydra

from rotorwind.tasks.common import output_dir, report_errors, setup_torch


@hydra.main(version_base=None, config_path="pkg://rotorwind.conf", config_name="simulate")
@report_errors
def main(cfg):
    from rotorwind.tasks.simulate import run

    setup_torch()
    summary = run(cfg, output_dir())
    print(
        f"{summary['case']}: {summary['sim_time_s']:.1f} s flown in {summary['wall_time_s']:.2f} s"
        f" -> {summary['log']}"
    )


if __name__ == "__main__":
    main()
