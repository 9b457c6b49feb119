"""Benchmark: python scripts/bench.py hydra.run.dir=DIR  (prints the figures, writes bench.json)"""

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")  # tiny matrices: BLAS threads only add sync cost

import hydra

from rotorwind.tasks.common import output_dir, report_errors, setup_torch


@hydra.main(version_base=None, config_path="pkg://rotorwind.conf", config_name="bench")
@report_errors
def main(cfg):
    from rotorwind.evaluation.bench import bench

    setup_torch(int(cfg.threads))
    r = bench(cfg, output_dir())
    lo, hi = r["paper_ekf_over_vt"]
    print(
        f"simulation {r['sim_s']:.3f} s | VT {r['vt_s']:.3f} s (numpy floor "
        f"{r['vt_floor_s']:.3f} s) | EKF {r['ekf_s']:.3f} s | ekf_accel {r['ekf_accel_s']:.3f} s | "
        f"smoother {r['smoother_s']:.3f} s | EKF/VT {r['ekf_over_vt']:.1f} (paper {lo:g}-{hi:g}) | "
        f"batched VT {r['vt_batch_flight_steps_per_s']:.0f} flight-steps/s "
        f"({r['vt_batch_flights']} flights, {r['vt_batch_kernel']} model; "
        f"{r['vt_batch_measured_flight_steps_per_s']:.0f} on their measured states) | "
        f"batched simulation {r['sim_batch_flight_steps_per_s']:.0f} flight-steps/s "
        f"({r['sim_batch_flights']} flights)"
    )


if __name__ == "__main__":
    main()
