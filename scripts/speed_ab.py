"""Interleaved speed A/B of two checkouts on one host (issue 14; the host's speed moves ±30 %).

    python scripts/speed_ab.py OLD_CHECKOUT [ROUNDS=4] [REPEATS=3]

Alternates ROUNDS processes of each code (the old one through PYTHONPATH=OLD_CHECKOUT/src, run
from OLD_CHECKOUT so it reads its own conf/): each flies the bench's case-3 flight and times, in
CPU seconds, its simulation, then the EKF, the accelerometer EKF, the smoother and the VT on it
(one warm-up estimate each), REPEATS times. Prints each process's (min, median) and the ratio
new / old of the minima over all.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

CHILD = """
import json, sys, time
from hydra import compose, initialize_config_module
from rotorwind.config import to_plain
from rotorwind.estimation.factory import build_estimator, coefficient_set, estimate
from rotorwind.flight.run import Setup, fly
from rotorwind.flight.sensors import SensorNoise
from rotorwind.tasks.common import setup_torch
from rotorwind.vehicle.params import VehicleParams
setup_torch()
with initialize_config_module("rotorwind.conf", version_base=None):
    cfg = to_plain(compose("bench"))
setup = Setup.from_config(cfg)
params = VehicleParams.from_config(cfg["vehicle"])
coefs = coefficient_set("networks", params, None)
design = SensorNoise.from_config(cfg["sensors"])
ESTIMATORS = ("ekf", "ekf_accel", "smoother", "vt")
out = {"sim": [], **{name: [] for name in ESTIMATORS}}
for _ in range(int(sys.argv[1])):
    t0 = time.process_time()
    log = fly(setup, False).log
    out["sim"].append(time.process_time() - t0)
    for name in ESTIMATORS:
        est = build_estimator(cfg[name], params, design, coefs)
        estimate(est, log)  # warm-up
        t0 = time.process_time()
        estimate(est, log)
        out[name].append(time.process_time() - t0)
print("SPEED_AB " + json.dumps(out))
"""


def _run(src: Path, cwd: Path, repeats: int) -> dict:
    env = {**os.environ, "PYTHONPATH": str(src), "OPENBLAS_NUM_THREADS": "1"}
    res = subprocess.run(
        [sys.executable, "-c", CHILD, str(repeats)],
        cwd=cwd,
        env=env,
        capture_output=True,
        text=True,
        check=False,
    )
    line = [x for x in res.stdout.splitlines() if x.startswith("SPEED_AB ")]
    if res.returncode or not line:
        sys.exit(f"speed_ab: the run in {cwd} failed:\n{res.stderr[-2000:]}")
    return json.loads(line[-1][len("SPEED_AB ") :])


def main(argv: list[str]) -> None:
    if not argv:
        sys.exit(__doc__)
    old = Path(argv[0]).resolve()
    if not (old / "src" / "rotorwind").is_dir():
        sys.exit(f"speed_ab: {old} is not a rotorwind checkout (no src/rotorwind)")
    rounds = int(argv[1]) if len(argv) > 1 else 4
    repeats = int(argv[2]) if len(argv) > 2 else 3
    runs = {"old": [], "new": []}
    for _ in range(rounds):
        for name, root in (("old", old), ("new", ROOT)):
            r = _run(root / "src", root, repeats)
            runs[name].append(r)
            summary = {
                k: (round(min(v), 3), round(sorted(v)[len(v) // 2], 3)) for k, v in r.items()
            }
            print(name, summary)
    for k in runs["new"][0]:
        lo = {n: min(min(r[k]) for r in runs[n]) for n in runs}
        ratio = lo["new"] / lo["old"]
        print(f"{k}: new {lo['new']:.3f} s, old {lo['old']:.3f} s, new/old {ratio:.2f}")


if __name__ == "__main__":
    main(sys.argv[1:])
