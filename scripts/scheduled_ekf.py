"""Refreshed vs scheduled EKF, five cases: python scripts/scheduled_ekf.py hydra.run.dir=DIR"""

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")  # tiny matrices: BLAS threads only add sync cost

import hydra

from rotorwind.tasks.common import output_dir, report_errors, setup_torch


@hydra.main(version_base=None, config_path="pkg://rotorwind.conf", config_name="scheduled_ekf")
@report_errors
def main(cfg):
    from rotorwind.experiments.scheduled import compare

    setup_torch()
    out = output_dir()
    res = compare(cfg, out)
    for v, s in res["summary"].items():
        print(
            f"{v}: tends to the true wind: refreshed {s['tends_to_truth']['ekf']}, scheduled "
            f"{s['tends_to_truth']['ekf_scheduled']}; in-flight time ratio {s['speedup_total']:.2f}"
        )
    print(f"done in {res['wall_time_s']:.1f} s -> {out}/scheduled_ekf.md")


if __name__ == "__main__":
    main()
