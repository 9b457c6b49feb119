"""Estimate the wind of a flight log: python scripts/estimate.py log=PATH estimator=vt|ekf"""

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")  # tiny matrices: BLAS threads only add sync cost

import hydra

from rotorwind.tasks.common import output_dir, report_errors, setup_torch


@hydra.main(version_base=None, config_path="pkg://rotorwind.conf", config_name="estimate")
@report_errors
def main(cfg):
    from rotorwind.tasks.estimate import run

    setup_torch()
    r = run(cfg, output_dir())
    print(
        f"{r['estimator']}: {r['wall_time_s']:.2f} s, mean {r['mean_est_mps']}, "
        f"rmse {r['rmse_mps']}"
    )


if __name__ == "__main__":
    main()
