"""Regenerate the five-case regression values from an evaluation run:
python scripts/regression_values.py results=runs/regression/results.json"""

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import hydra

from rotorwind.tasks.common import report_errors


@hydra.main(version_base=None, config_path="pkg://rotorwind.conf", config_name="regression")
@report_errors
def main(cfg):
    from rotorwind.evaluation.regression import write_values

    stored = write_values(cfg)
    n = sum(len(e) for v in stored["values"].values() for c in v.values() for e in c.values())
    print(f"{cfg.out}: {n} values, overrides {stored['overrides']}")


if __name__ == "__main__":
    main()
