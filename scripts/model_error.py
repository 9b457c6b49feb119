"""Model-error budget: python scripts/model_error.py [parameters=[mass]]  (docs/model_error.md)"""

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")  # tiny matrices: BLAS threads only add sync cost

import hydra

from rotorwind.tasks.common import output_dir, report_errors, setup_torch


@hydra.main(version_base=None, config_path="pkg://rotorwind.conf", config_name="model_error")
@report_errors
def main(cfg):
    from rotorwind.experiments.model_error import markdown, run_budget

    setup_torch()
    out = output_dir()
    result = run_budget(cfg, out, progress=bool(cfg.get("progress", True)))
    print(markdown(result), end="")
    print(f"written: {out / 'model_error.json'}, {out / 'model_error.md'}")


if __name__ == "__main__":
    main()
