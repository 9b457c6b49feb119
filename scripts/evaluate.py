"""The five-case evaluation: python scripts/evaluate.py hydra.run.dir=DIR"""

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")  # tiny matrices: BLAS threads only add sync cost

import hydra

from rotorwind.tasks.common import output_dir, report_errors, setup_torch


@hydra.main(version_base=None, config_path="pkg://rotorwind.conf", config_name="evaluate")
@report_errors
def main(cfg):
    from rotorwind.evaluation.evaluate import evaluate

    setup_torch()
    out = output_dir()
    res = evaluate(cfg, out)
    failed = [c["name"] for c in res["checks"][res["primary_variant"]] if not c["pass"]]
    print(
        f"evaluation done in {res['wall_time_s']:.1f} s -> {out}/report.md "
        f"({len(failed)} of the paper's bars missed with {res['primary_variant']} sensors)"
    )


if __name__ == "__main__":
    main()
