"""Verification of exported networks against the analytic models (issue #3, item 6).

Every network is compared with its analytic coefficient on a fresh uniform sample (at least
100,000 points per box, a seed the training never used) and on a dense grid of the box.  The
criterion (MODELING.md s.5): max |NN - analytic| < target % of max |analytic| over the box.  For
a coefficient that is identically zero over its box (axial symmetry) that ratio is 0/0, so its
criterion is absolute: max |NN| == 0 (its network's output scale is 0 by construction).
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping
from pathlib import Path

import torch

from .. import config
from ..errors import ConfigError
from ..vehicle.params import VehicleParams
from .coefficient_set import reference_point
from .data import (
    GROUP_INPUTS,
    GROUP_NAMES,
    GROUPS,
    Analytic,
    NearOp,
    compute_derivatives,
    grid_box,
    uniform_box,
)

MIN_SAMPLES = 100_000
SCHEDULED = ("controls", "delta", "rate", "control")  # the operating-point schedule's quantities


def coefficient_errors(names, y_nn, y, target_pct, zero_tol, near=None):
    """Per-coefficient max errors.  y_nn, y: (m, n) network / analytic values; near: optional
    (m, n) bool mask of the near-operating-point region.  Returns a list of dicts."""
    rows = []
    for i, name in enumerate(names):
        err = float((y_nn[i] - y[i]).abs().max())
        val = float(y[i].abs().max())
        zero = val < zero_tol if zero_tol > 0 else val == 0.0
        if zero:
            nn_max = float(y_nn[i].abs().max())
            pct = 0.0 if nn_max == 0.0 else math.inf
            passed = nn_max == 0.0
        else:
            pct = 100.0 * err / val
            passed = pct < target_pct
        row = {
            "name": name,
            "max_abs_err": err,
            "max_abs_value": val,
            "max_err_pct": pct,
            "zero_by_symmetry": bool(zero),
            "passed": bool(passed),
        }
        if near is not None:
            m = near[i]
            if bool(m.any()):
                e_near = float((y_nn[i][m] - y[i][m]).abs().max())
                v_near = float(y[i][m].abs().max())
                row["near_op_max_abs_err"] = e_near
                row["near_op_max_abs_value"] = v_near
                row["near_op_err_pct_of_box_max"] = 0.0 if zero else 100.0 * e_near / val
                row["near_op_err_pct_of_local_max"] = (
                    0.0 if e_near == 0.0 else (100.0 * e_near / v_near if v_near > 0 else math.inf)
                )
        rows.append(row)
    return rows


def format_table(rows) -> str:
    w = max([12, *(len(r["name"]) + 1 for r in rows)])  # the schedule's names are longer
    head = (
        f"{'coefficient':<{w}}{'max |error|':>14}{'max |value|':>14}{'error %':>11}"
        f"{'near-op %':>11}  pass"
    )
    lines = [head, "-" * len(head)]
    for r in rows:
        near = r.get("near_op_err_pct_of_box_max")
        near_s = f"{near:>11.4f}" if near is not None else f"{'-':>11}"
        note = " (zero by symmetry: max|NN| == 0)" if r["zero_by_symmetry"] else ""
        lines.append(
            f"{r['name']:<{w}}{r['max_abs_err']:>14.4e}{r['max_abs_value']:>14.4e}"
            f"{r['max_err_pct']:>11.4f}{near_s}  {'yes' if r['passed'] else 'NO'}{note}"
        )
    return "\n".join(lines)


def json_safe(obj):
    """inf/nan -> None (JSON has neither)."""
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    if isinstance(obj, Mapping):
        return {k: json_safe(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [json_safe(v) for v in obj]
    return obj


def _int(cfg, key, lo):
    v = config.get(cfg, key)
    if isinstance(v, bool) or not isinstance(v, int) or v < lo:
        raise ConfigError(key, f"expected an integer >= {lo}, got {v!r}")
    return v


def near_op_mask(group, x, op, near: NearOp):
    a, b = x[:, 0], x[:, 1]
    m = (a - op.alpha).abs() <= near.alpha_halfwidth
    if group == "shroud":
        return m & (b >= near.k[0]) & (b <= near.k[1])
    return m & ((b - op.gamma).abs() <= near.gamma_halfwidth)


def schedule_errors(P, cs, cfg: Mapping, prefix: str = "schedule.") -> list:
    """The operating-point schedule (`surrogate.schedule`) against direct trims between its
    nodes: controls and Delta at (V, climb), the rate and control derivatives at the level
    trim (what the loads use); and the same in body axes at each sideslip of `sideslips_deg`
    against a direct sideslip trim (rows `schedule.sideslip.*`).  Criterion per quantity:
    max |scheduled - direct| < target % of the quantity's max |value| over the table."""
    from .schedule import default_spec, delta_of, operating_schedule, trim_point

    lists = {}
    for key in ("speeds_mps", "climbs_mps", "sideslips_deg"):
        v = config.get(cfg, key, prefix)
        if not isinstance(v, list | tuple) or not v:
            raise ConfigError(f"{prefix}{key}", f"expected a non-empty list, got {v!r}")
        lo, hi = {"speeds_mps": (0.0, None), "sideslips_deg": (-90.0, 90.0)}.get(key, (None, None))
        for i, x in enumerate(v):
            config.check_number(f"{prefix}{key}[{i}]", x, lo=lo, hi=hi)
        lists[key] = [float(x) for x in v]
    target = config.number(cfg, "target_pct", prefix, lo=0.0, strict_lo=True)
    spec = default_spec()
    sched = operating_schedule(P, cs, spec)
    u_net = cs.controls_ref.tolist()
    err = {(k, b != 0.0): 0.0 for k in SCHEDULED for b in (0.0, 1.0)}
    betas = sorted({0.0, *(math.radians(b) for b in lists["sideslips_deg"])})
    for v in lists["speeds_mps"]:
        top = float(max(abs(c) for c in spec.climbs(v)))
        for c in sorted({max(-top, min(top, c)) for c in lists["climbs_mps"]}):
            for b in betas:
                pt = trim_point(P, v, c, spec.altitude, u_net, spec.derivative_step, beta=b)
                got = sched.values(v, pt.alpha, b)
                ref = {"controls": pt.controls, "delta": delta_of(pt, cs, spec.delta_against)}
                if c == 0.0:
                    ref.update(rate=pt.rate, control=pt.control)
                for k, r in ref.items():
                    err[k, b != 0.0] = max(err[k, b != 0.0], float(abs(got[k] - r).max()))
    t = sched.table
    rows = []
    for turned in (False, True):
        for k in SCHEDULED:
            val = float(abs(getattr(t, k)).max())
            pct = 100.0 * err[k, turned] / val
            rows.append(
                {
                    "name": f"schedule.{'sideslip.' if turned else ''}{k}",
                    "max_abs_err": err[k, turned],
                    "max_abs_value": val,
                    "max_err_pct": pct,
                    "zero_by_symmetry": False,
                    "passed": bool(pct < target),
                }
            )
    return rows


def ref_step(cs) -> float:
    return float(cs.manifest["groups"]["rotor"].get("derivative_step", 1e-5))


def verify(cfg, run_dir=None) -> dict:
    """Compare every network with the analytic model; write verify.json into run_dir.

    cfg keys: vehicle, checkpoints (folder or null: the shipped ones), n_samples (>= 100,000),
    grid_points, seed, target_pct, near_op, schedule (the operating-point schedule's check:
    speeds_mps, climbs_mps, target_pct).  Returns the report (also in verify.json); its
    "passed" is False if any network misses the target.
    """
    from .export import load_coefficient_set

    cfg = config.to_plain(cfg)
    n = _int(cfg, "n_samples", MIN_SAMPLES)
    n_grid = _int(cfg, "grid_points", 2)
    seed = _int(cfg, "seed", 0)
    target = config.number(cfg, "target_pct", lo=0.0, strict_lo=True)
    zero_tol = config.number(cfg, "zero_tol", lo=0.0)
    near = NearOp.from_config(config.get(cfg, "near_op"), "near_op.")
    threads = _int(cfg, "threads", 1)
    torch.set_num_threads(threads)
    P = VehicleParams.from_config(config.get(cfg, "vehicle"))
    ckpt = cfg.get("checkpoints")
    cs = load_coefficient_set(ckpt, P)
    analytic = Analytic(P, cs.controls_ref.tolist(), check_convergence=True)
    ref = cs.manifest["groups"]["rotor"]["reference_point"]
    op = reference_point(P, ref["speed_mps"], ref["altitude_m"])

    rows = []
    gen = torch.Generator().manual_seed(seed)
    for g in GROUPS:
        box = tuple(cs.box[name] for name in GROUP_INPUTS[g])
        x = torch.cat([uniform_box(n, box, gen), grid_box(n_grid, box)], 0)
        y = analytic(g, x).T
        fn = cs.shroud if g == "shroud" else cs.rotor
        with torch.no_grad():
            y_nn = fn(x[:, 0], x[:, 1]).T
        mask = near_op_mask(g, x, op, near).expand(6, -1)
        rows += coefficient_errors(GROUP_NAMES[g], y_nn, y, target, zero_tol, mask)

    # the stored derivatives must be those of this vehicle at the stored reference point
    der = compute_derivatives(P, op, ref_step(cs))
    der_err = {
        "controls_ref": float((der.controls_ref - cs.controls_ref).abs().max()),
        "rotor_rate_derivatives": float((der.rotor_rate - cs.rotor_rate_derivatives).abs().max()),
        "rotor_control_derivatives": float(
            (der.rotor_control - cs.rotor_control_derivatives).abs().max()
        ),
        "shroud_rate_derivatives": float(
            (der.shroud_rate - cs.shroud_rate_derivatives).abs().max()
        ),
    }
    der_ok = all(v <= 1e-9 for v in der_err.values())
    sched_rows = schedule_errors(P, cs, config.get(cfg, "schedule"))
    report = {
        "checkpoints": str(cs.path.parent),
        "vehicle_digest": cs.vehicle_digest,
        "n_samples_per_box": n,
        "grid_points_per_axis": n_grid,
        "seed": seed,
        "target_pct": target,
        "box": {k: list(v) for k, v in cs.box.items()},
        "near_op": {
            "alpha": op.alpha,
            "gamma": op.gamma,
            "alpha_halfwidth_rad": near.alpha_halfwidth,
            "k": list(near.k),
            "gamma_halfwidth": near.gamma_halfwidth,
        },
        "coefficients": rows,
        "derivative_max_abs_diff": der_err,
        "derivatives_ok": der_ok,
        "schedule": sched_rows,
        "passed": all(r["passed"] for r in rows + sched_rows) and der_ok,
    }
    if run_dir is not None:
        out = Path(run_dir) / "verify.json"
        out.parent.mkdir(parents=True, exist_ok=True)
        out.write_text(json.dumps(json_safe(report), indent=1) + "\n")
        report["path"] = str(out)
    return report
