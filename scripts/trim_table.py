"""Trim table: python scripts/trim_table.py (prints a markdown table, writes trim_table.*)"""

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")  # tiny matrices: BLAS threads only add sync cost

import hydra

from rotorwind.tasks.common import output_dir, report_errors, setup_torch


@hydra.main(version_base=None, config_path="pkg://rotorwind.conf", config_name="trim_table")
@report_errors
def main(cfg):
    from rotorwind.tasks.trim_table import markdown, run

    setup_torch()
    print(markdown(run(cfg, output_dir())))


if __name__ == "__main__":
    main()
