"""Summarise a claim sweep: python scripts/claims.py claim=amax|refresh sweep_dir=DIR"""

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")  # tiny matrices: BLAS threads only add sync cost

import hydra

from rotorwind.tasks.common import output_dir, report_errors


@hydra.main(version_base=None, config_path="pkg://rotorwind.conf", config_name="claims")
@report_errors
def main(cfg):
    from rotorwind.experiments.claims import run

    for row in run(cfg, output_dir()):
        print(row)


if __name__ == "__main__":
    main()
