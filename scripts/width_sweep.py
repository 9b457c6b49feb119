"""Summarise a hidden-width sweep (issue 7): max held-out error per coefficient vs width.

python scripts/train.py -m +experiment=width_sweep
python scripts/width_sweep.py sweep_dir=multirun/width_sweep/<time> [compare_dirs=[DIR2]]
"""

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")  # tiny matrices: BLAS threads only add sync cost

import hydra

from rotorwind.tasks.common import report_errors


@hydra.main(version_base=None, config_path="pkg://rotorwind.conf", config_name="width_sweep")
@report_errors
def main(cfg):
    from rotorwind.experiments.width_sweep import markdown, run

    result = run(cfg)
    print(markdown(result), end="")
    print(f"written: {cfg.out_dir or cfg.sweep_dir}/width_sweep.{{json,md,png}}")


if __name__ == "__main__":
    main()
