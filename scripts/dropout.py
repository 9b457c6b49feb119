"""Sensor-dropout study: python scripts/dropout.py [gap_s=[24.5,25.5]]"""

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")  # tiny matrices: BLAS threads only add sync cost

import hydra

from rotorwind.tasks.common import output_dir, report_errors, setup_torch


@hydra.main(version_base=None, config_path="pkg://rotorwind.conf", config_name="dropout")
@report_errors
def main(cfg):
    from rotorwind.experiments.dropout import dropout_study

    setup_torch()
    out = dropout_study(cfg, output_dir())
    for name, r in out["estimators"].items():
        print(
            f"{name}: mean shift after the gap {r['mean_shift_after_gap_mps']} m/s "
            f"(max {r['max_abs_shift_after_gap_mps']:.4f}); {r['uncovered_samples']} samples "
            "not covered"
        )


if __name__ == "__main__":
    main()
