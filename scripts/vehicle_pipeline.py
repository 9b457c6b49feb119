"""One vehicle through the whole pipeline: trim, data + training, verification, flight, estimates.

python scripts/vehicle_pipeline.py                              # conf/vehicle/small_fan.yaml
python scripts/vehicle_pipeline.py vehicle=myfan speed_mps=22 'hydra.searchpath=[file://DIR]'
python scripts/vehicle_pipeline.py 'train_overrides=["+width_budget=reduced"]' target_pct=3
python scripts/vehicle_pipeline.py case=case1 case.duration_s=20 'estimators=[vt]'
Writes out_dir/ (default runs/vehicle_pipeline/<vehicle>): checkpoints/, train/, verify/,
flight/, estimate_<name>/ and pipeline.json; never the shipped checkpoints/.
"""

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")  # tiny matrices: BLAS threads only add sync cost

from pathlib import Path

import hydra

from rotorwind.tasks.common import output_dir, report_errors


@hydra.main(version_base=None, config_path="pkg://rotorwind.conf", config_name="vehicle_pipeline")
@report_errors
def main(cfg):
    from rotorwind.tasks.vehicle_pipeline import run

    s = run(cfg, output_dir(), scripts_dir=Path(__file__).resolve().parent)
    print(f"vehicle {s['vehicle_digest']} at {s['speed_mps']} m/s -> {s['out_dir']}/pipeline.json")
    print(f"  trim: theta {s['trim']['theta_deg']:.2f} deg, k {s['trim']['k']:.3f}")
    worst = max(s["verification"]["max_err_pct"].values())
    print(f"  networks: worst {worst:.3f} %, verification passed {s['verification']['passed']}")
    for name, e in s["estimates"].items():
        print(
            f"  {name}: mean {e['mean_est_mps']} (true {e['mean_true_mps']}), rmse {e['rmse_mps']}"
        )


if __name__ == "__main__":
    main()
