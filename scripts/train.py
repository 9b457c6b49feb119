"""Train the twelve coefficient networks and export them (issue #3).

python scripts/train.py                       # from scratch, exports into checkpoints/
python scripts/train.py hydra.run.dir=runs/train/X resume=true
python scripts/train.py -m optimizer.phases.lbfgs_l4.epochs=500,1250 export_dir=/tmp/sweep
"""

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")  # tiny matrices: BLAS threads only add sync cost

import json
import sys

import hydra
from hydra.core.hydra_config import HydraConfig
from hydra.types import RunMode
from omegaconf import DictConfig

from rotorwind.surrogate.train import train


@hydra.main(version_base="1.3", config_path="pkg://rotorwind.conf", config_name="train")
def main(cfg: DictConfig) -> None:
    summary = train(cfg)
    rows = {k: v["max_err_pct"] for k, v in summary["coefficients"].items()}
    print(
        json.dumps(
            {
                "wall_time_s": round(summary["wall_time_s"], 1),
                "phases": summary["training"]["phases"],
                "max_err_pct": rows,
                "passed": summary["passed"],
                "exported": summary["exported"],
            },
            indent=1,
        )
    )
    # a single run that misses the target fails; a sweep job only reports (the sweep goes on)
    if summary["complete"] and not summary["passed"] and HydraConfig.get().mode == RunMode.RUN:
        sys.exit(1)


if __name__ == "__main__":
    main()
