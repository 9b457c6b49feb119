"""The envelope evaluation (issue 11): python scripts/envelope.py hydra.run.dir=DIR"""

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")  # tiny matrices: BLAS threads only add sync cost

import hydra

from rotorwind.tasks.common import output_dir, report_errors, setup_torch


@hydra.main(version_base=None, config_path="pkg://rotorwind.conf", config_name="envelope")
@report_errors
def main(cfg):
    from rotorwind.experiments.envelope import run

    setup_torch()
    out = output_dir()
    res = run(cfg, out)
    met = sum(c["pass"] for c in res["checks"])
    print(
        f"envelope: {len(res['flights'])} flights in {res['wall_time_s']:.0f} s, "
        f"{met} of {len(res['checks'])} goals met -> {out}/envelope.md"
    )


if __name__ == "__main__":
    main()
