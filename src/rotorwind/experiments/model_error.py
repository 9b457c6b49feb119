"""Model-error budget (issue 12 item 6): wind bias per unit error of each vehicle parameter.

The truth is flown with one parameter perturbed by +step % (and -step % for the linearity
check), the estimators are built with the nominal vehicle, the sensors are noise-free, and the
window-mean wind bias <w_hat> - <w> is differenced against the nominal flight's.  Accelerometer
biases are added to the nominal flight's log (the flight itself is unchanged).  The slope is
the central difference (b+ - b-) / (2 step) [m/s per % or per 0.01 m/s^2], and the tolerance
for a target bias is target / max |slope| over the three components.
"""

from __future__ import annotations

import copy
import dataclasses
from pathlib import Path

import numpy as np
from tqdm.auto import tqdm

from .. import config
from ..atomic import write_json, write_text
from ..errors import ConfigError
from ..estimation.factory import build_estimator, coefficient_set, estimate
from ..estimation.fit_check import model_fit
from ..flight.run import Setup, fly
from ..flight.sensors import ZERO_NOISE, SensorNoise
from ..vehicle.params import VehicleParams

#: name -> (keys into the vehicle config, description); each is scaled by (1 + step/100).
PARAMETERS = {
    "mass": (("mass_kg",), "mass m [kg]"),
    "inertia": (("inertia_kgm2",), "inertia Ixx, Iyy, Izz together [kg m^2]"),
    "rotor_radius": (("rotor", "radius_m"), "rotor radius R [m]"),
    "lift_slope": (("rotor", "lift_slope_per_rad"), "blade lift slope a [1/rad]"),
    "drag_fx": (("shroud", "f_x_m2"), "edgewise drag area f_x [m^2]"),
    "drag_fz": (("shroud", "f_z_m2"), "axial drag area f_z [m^2]"),
}
AXES = ("x", "y", "z")


def perturbed_vehicle(vehicle: dict, name: str, pct: float) -> dict:
    """A copy of the vehicle config with parameter `name` scaled by (1 + pct / 100)."""
    keys, _ = PARAMETERS[name]
    out = copy.deepcopy(vehicle)
    node = out
    for k in keys[:-1]:
        node = node[k]
    value = node[keys[-1]]
    scale = 1.0 + pct / 100.0
    node[keys[-1]] = [v * scale for v in value] if isinstance(value, list) else value * scale
    return out


def source(kind: str, name: str) -> str:
    """Table row name of an error source: the parameter, or accel_bias_<axis>."""
    return f"accel_bias_{name}" if kind == "accel" else name


def window_bias(log, est, window) -> np.ndarray:
    """<w_hat> - <w> over the window [m/s] (3,)."""
    t0, t1 = window
    keep = (log.t >= t0) & (log.t <= t1)
    return (est.wind[keep] - log.wind_true[keep]).mean(0)


@dataclasses.dataclass(frozen=True)
class BudgetSpec:
    """What the budget runs: parameters, steps, estimators, window, target."""

    parameters: tuple[str, ...]
    step_pct: float
    accel_bias: float
    accel_axes: tuple[str, ...]
    linearity: bool
    estimators: tuple[str, ...]
    window: tuple[float, float]
    target: float

    @classmethod
    def from_config(cls, cfg: dict) -> BudgetSpec:
        """From conf/model_error.yaml (ConfigError names a bad key)."""
        params = tuple(config.get(cfg, "parameters"))
        for p in params:
            if p not in PARAMETERS:
                raise ConfigError("parameters", f"unknown {p!r}; one of {tuple(PARAMETERS)}")
        axes = tuple(config.get(cfg, "accel_axes"))
        for a in axes:
            if a not in AXES:
                raise ConfigError("accel_axes", f"unknown axis {a!r}; one of {AXES}")
        names = tuple(config.get(cfg, "estimators"))
        for n in names:
            if n not in cfg.get("estimator_configs", {}):
                raise ConfigError("estimators", f"{n!r} has no entry in estimator_configs")
        duration = config.positive(cfg["case"], "duration_s", "case.")
        raw = config.get(cfg, "window_s")
        raw = [raw[0], duration if raw[1] is None else raw[1]] if isinstance(raw, list) else raw
        window = config.vector({"window_s": raw}, "window_s", 2, lo=0.0, hi=duration)
        if window[1] <= window[0]:
            raise ConfigError("window_s", f"end must exceed start, got {list(window)}")
        return cls(
            parameters=params,
            step_pct=config.number(cfg, "step_pct", lo=0.1, hi=20.0),
            accel_bias=config.positive(cfg, "accel_bias_mps2"),
            accel_axes=axes,
            linearity=bool(config.get(cfg, "linearity")),
            estimators=names,
            window=window,
            target=config.positive(cfg, "target_bias_mps"),
        )


def run_budget(cfg, out_dir: Path | None = None, progress: bool = True) -> dict:
    """Fly, estimate and tabulate; writes model_error.json / .md into out_dir when given."""
    cfg = config.to_plain(cfg)
    spec = BudgetSpec.from_config(cfg)
    nominal = VehicleParams.from_config(cfg["vehicle"])
    design = SensorNoise.from_config(cfg["sensors"])  # the estimators' R
    coefs = coefficient_set(cfg.get("coefficients", "networks"), nominal, cfg.get("checkpoints"))
    estimators = {
        n: build_estimator(copy.deepcopy(cfg["estimator_configs"][n]), nominal, design, coefs)
        for n in spec.estimators
    }
    flight_cfg = {**cfg, "sensors": {**cfg["sensors"], **ZERO_NOISE}}
    signs = (1.0, -1.0) if spec.linearity else (1.0,)
    jobs = [("nominal", None, 0.0)]
    jobs += [("param", p, s * spec.step_pct) for p in spec.parameters for s in signs]
    jobs += [("accel", a, s * spec.accel_bias) for a in spec.accel_axes for s in signs]
    biases: dict = {}
    alarms: dict = {}
    nominal_log = None
    bar = tqdm(total=len(jobs) * len(estimators), desc="model-error runs", disable=not progress)
    for kind, name, delta in jobs:
        if kind == "accel":
            log = dataclasses.replace(nominal_log, accel=nominal_log.accel.copy())
            log.accel[:, AXES.index(name)] += delta
        else:
            veh = (
                cfg["vehicle"]
                if kind == "nominal"
                else perturbed_vehicle(cfg["vehicle"], name, delta)
            )
            log = fly(Setup.from_config({**flight_cfg, "vehicle": veh}), progress=False).log
            nominal_log = log if kind == "nominal" else nominal_log
        for est_name, estimator in estimators.items():
            (est,) = estimate(estimator, log)
            key = "nominal" if kind == "nominal" else f"{source(kind, name)}:{delta:+g}"
            biases.setdefault(est_name, {})[key] = window_bias(log, est, spec.window).tolist()
            fit = model_fit(estimator, log, est, design, cfg.get("fit_check"))
            if fit is not None:  # what the bias alarm says on this log
                alarms.setdefault(est_name, {})[key] = {
                    "alarm": fit["alarm"],
                    "max_abs_z": fit["max_abs_z"],
                    "channel": fit["worst"]["channel"] if fit["worst"] else None,
                    "residual": fit["worst"]["residual"] if fit["worst"] else None,
                }
            bar.update()
    bar.close()
    result = tabulate(biases, spec)
    result["alarm"] = alarms
    result["setup"] = {
        "case": cfg["case"].get("name"),
        "seed": cfg["case"].get("seed"),
        "duration_s": cfg["case"].get("duration_s"),
        "speed_mps": cfg["case"].get("speed_mps"),
        "window_s": list(spec.window),
        "step_pct": spec.step_pct,
        "accel_bias_mps2": spec.accel_bias,
        "sensors": "noise-free (estimators use the configured R)",
    }
    if out_dir is not None:
        out_dir = Path(out_dir)
        write_json(out_dir / "model_error.json", result)
        write_text(out_dir / "model_error.md", markdown(result))
    return result


def slope_entry(b0, bp, bm, step: float, target: float) -> dict:
    """Bias slope per unit (central, or one-sided without bm), linearity and tolerance."""
    b0, bp = np.asarray(b0), np.asarray(bp)
    if bm is None:
        slope, nonlin = (bp - b0) / step, None
    else:
        bm = np.asarray(bm)
        slope = (bp - bm) / (2 * step)
        # |b+ + b- - 2 b0| / |b+ - b-|: 0 for a linear response, per component's worst
        spread = np.abs(bp - bm).max()
        nonlin = float(np.abs(bp + bm - 2 * b0).max() / spread) if spread > 0 else 0.0
    worst = float(np.abs(slope).max())
    return {
        "slope": slope.tolist(),
        "bias_plus": (bp - b0).tolist(),
        "bias_minus": None if bm is None else (bm - b0).tolist(),
        "nonlinearity": nonlin,
        "tolerance": target / worst if worst > 0 else None,
    }


def tabulate(biases: dict, spec: BudgetSpec) -> dict:
    """Per estimator and error source: slope [m/s per % or per accel unit], tolerance."""
    table = {}
    for est_name, b in biases.items():
        b0, rows = b["nominal"], {}
        for p in spec.parameters:
            s = spec.step_pct
            rows[p] = {
                "unit": "m/s per %",
                "tolerance_unit": "%",
                **slope_entry(b0, b[f"{p}:{s:+g}"], b.get(f"{p}:{-s:+g}"), s, spec.target),
            }
        for a in spec.accel_axes:
            s = spec.accel_bias
            k = source("accel", a)
            entry = slope_entry(b0, b[f"{k}:{s:+g}"], b.get(f"{k}:{-s:+g}"), 1.0, spec.target)
            # the step is one accel_bias unit: slope per accel_bias, tolerance in m/s^2
            entry["tolerance"] = None if entry["tolerance"] is None else entry["tolerance"] * s
            rows[k] = {
                "unit": f"m/s per {s:g} m/s^2",
                "tolerance_unit": "m/s^2",
                **entry,
            }
        table[est_name] = {"nominal_bias_mps": b0, "sources": rows}
    return {"target_bias_mps": spec.target, "estimators": table, "raw_bias_mps": biases}


def tolerance(entry: dict) -> str:
    """'±x unit', or why there is no limit (no bias: the estimator does not read it)."""
    tol, unit = entry["tolerance"], entry["tolerance_unit"]
    if tol is None:
        return "no bias (not read)"
    if (unit == "%" and tol > 100) or (unit != "%" and tol > 1):
        return f"not limiting (> {100 if unit == '%' else 1} {unit})"
    return f"±{tol:.2g} {unit}"


def markdown(result: dict) -> str:
    """The budget as a markdown table (one row per error source and estimator)."""
    target = result["target_bias_mps"]
    alarms = result.get("alarm") or {}

    def alarm(est: str, src: str) -> str:
        """' z (channel) |' of the +step run: the bias alarm's max |z| there."""
        if not alarms:
            return ""
        hit = [v for k, v in alarms.get(est, {}).items() if k.split(":")[0] == src][:1]
        if not hit:
            return " - |"
        h = hit[0]
        return f" {h['max_abs_z']:.1f}{' **alarm**' if h['alarm'] else ''} ({h['channel']}) |"

    head = " alarm max \\|z\\| at +step |" if alarms else ""
    lines = [
        "| error source | estimator | bias u_g, v_g, w_g per unit | unit | nonlinearity | "
        f"must be known to (for {target:g} m/s) |{head}",
        "|---|---|---|---|---|---|" + ("---|" if alarms else ""),
    ]
    names = list(result["estimators"])
    sources = list(result["estimators"][names[0]]["sources"])
    for src in sources:
        for n in names:
            e = result["estimators"][n]["sources"][src]
            slope = ", ".join(f"{v:+.3f}" for v in e["slope"])
            nl = "-" if e["nonlinearity"] is None else f"{e['nonlinearity']:.2f}"
            cells = f"| {src} | {n} | {slope} | {e['unit']} | {nl} | {tolerance(e)} |"
            lines.append(cells + alarm(n, src))
    return "\n".join(lines) + "\n"
