"""Batched Monte Carlo (evaluation/monte_carlo.py): python scripts/monte_carlo.py hydra.run.dir=D"""

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")  # tiny matrices: BLAS threads only add sync cost

import hydra

from rotorwind.tasks.common import output_dir, report_errors, setup_torch


@hydra.main(version_base=None, config_path="pkg://rotorwind.conf", config_name="monte_carlo")
@report_errors
def main(cfg):
    from rotorwind.evaluation.monte_carlo import run

    setup_torch()
    out = output_dir()
    res = run(cfg, out)
    print(
        f"{len(res['seeds'])} seeds: batched flights {res['sim_batch_s']:.1f} s, "
        f"evaluations {res['evaluate_s']:.1f} s -> {out}/summary/aggregate.md"
    )


if __name__ == "__main__":
    main()
