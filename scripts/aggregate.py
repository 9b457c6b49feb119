"""Aggregate a Monte-Carlo sweep: python scripts/aggregate.py sweep_dir=multirun/evaluate/<time>"""

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")  # tiny matrices: BLAS threads only add sync cost

import hydra

from rotorwind.tasks.common import output_dir, report_errors


@hydra.main(version_base=None, config_path="pkg://rotorwind.conf", config_name="aggregate")
@report_errors
def main(cfg):
    from rotorwind.evaluation.aggregate import markdown, run

    agg = run(cfg, output_dir())
    print(markdown(agg, float(cfg.confidence)))


if __name__ == "__main__":
    main()
