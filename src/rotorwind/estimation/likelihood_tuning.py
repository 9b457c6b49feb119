"""The wind model's free constants chosen from the log itself: maximum innovation likelihood.

No truth is used.  For a linear Gaussian model the innovation (prediction-error) likelihood
sum_k log N(e_k; 0, S_k) of the Kalman filter is the exact marginal likelihood p(y | theta) of
the measurements; it is maximised over the parameters of each candidate wind model
(`wind_process.parameter_names`) and the model with the best Bayesian information criterion
(log L - k/2 log n) is kept.

Search: in log10 of every parameter, a coordinate grid around the current centre; all the
coordinates' grids (and the centre) go into ONE batched filter pass, the centre moves to the
combination of each coordinate's best value (or to the best point seen, if that combination
was worse), and the spans shrink.  The tuning runs on block pseudo-measurements (the wind
taken constant over `block` samples: 10 at 100 Hz puts the measurements at 10 Hz), which
costs a tenth of the full-rate filter and changes little in the likelihood of winds that
vary over seconds.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .. import config
from ..errors import ConfigError
from .linear_gaussian import PseudoMeasurements, innovation_loglik_sequential
from .wind_process import MODELS, Discrete, Prior, discretise, parameter_names

#: log10 bounds of each kind of parameter (natural units): process intensities, stds, times.
BOUNDS = {"q": (-9.0, 2.0), "sigma": (-3.0, 0.7), "time_s": (-0.5, 3.0), "scale_m": (0.5, 3.5)}


def _kind(name: str) -> str:
    return (
        "q" if name.startswith("q_") else name.split("_")[0] if name.startswith("sigma") else name
    )


@dataclass(frozen=True)
class TuningConfig:
    models: tuple = ("random_walk", "integrated_random_walk", "dryden")
    start: dict = field(default_factory=dict)  # model -> initial parameters (natural units)
    block: int = 10  # samples per tuning pseudo-measurement
    grid_points: int = 5  # per coordinate and pass (odd: the centre is one of them)
    passes: int = 5
    span_decades: float = 1.5  # initial half-width of each coordinate's grid [log10]
    shrink: float = 0.5  # span factor per pass

    @classmethod
    def from_config(cls, cfg, prefix: str = "estimator.tuning.") -> TuningConfig:
        """Validated TuningConfig from the `tuning` block (spans in log10 decades); ConfigError
        names a bad key."""
        cfg = config.to_plain(cfg)
        models = tuple(str(m) for m in config.get(cfg, "models", prefix))
        for m in models:
            if m not in MODELS:
                raise ConfigError(prefix + "models", f"unknown {m!r}; one of {MODELS}")
        if not models:
            raise ConfigError(prefix + "models", "need at least one model")
        start = config.get(cfg, "start", prefix)
        starts = {}
        for m in models:
            names = parameter_names(m)
            starts[m] = config.vector(
                start, m, len(names), prefix + "start.", lo=0.0, strict_lo=True
            )
        points = int(config.number(cfg, "grid_points", prefix, lo=3))
        if points % 2 == 0:
            raise ConfigError(prefix + "grid_points", f"must be odd, got {points}")
        return cls(
            models=models,
            start=starts,
            block=int(config.number(cfg, "block_samples", prefix, lo=1)),
            grid_points=points,
            passes=int(config.number(cfg, "passes", prefix, lo=1)),
            span_decades=config.positive(cfg, "span_decades", prefix),
            shrink=config.number(cfg, "shrink", prefix, lo=0.05, hi=0.95),
        )


def _bounds(model: str) -> np.ndarray:
    return np.array([BOUNDS[_kind(n)] for n in parameter_names(model)])


def loglik(model: str, theta, pm: PseudoMeasurements, dt: float, airspeed: float, prior: Prior):
    """Innovation log-likelihood (K,) of K parameter sets theta (K, d) on pseudo-measurements
    pm taken every dt [s]."""
    return innovation_loglik_sequential(discretise(model, theta, dt, airspeed, prior), pm)


def _ascent(model, start, cfg: TuningConfig):
    """Coordinate-grid ascent of the log-likelihood in log10 parameters (see module), as a
    generator: yields each pass's candidates (K, d) [log10], is sent their logliks (K,), and
    returns the result (so that `tune` can run every model's pass in one filter)."""
    lo, hi = _bounds(model).T
    centre = np.clip(np.log10(np.asarray(start, dtype=float)), lo, hi)
    d = len(centre)
    offsets = np.linspace(-1.0, 1.0, cfg.grid_points)
    offsets = offsets[offsets != 0.0]
    span = cfg.span_decades
    best = (-np.inf, centre)
    evaluations = 0
    for _ in range(cfg.passes):
        cands = [centre]
        for i in range(d):
            for o in offsets:
                c = centre.copy()
                c[i] = np.clip(c[i] + o * span, lo[i], hi[i])
                cands.append(c)
        cands = np.array(cands)
        ll = yield cands
        evaluations += len(cands)
        k = int(np.argmax(ll))
        if ll[k] > best[0]:
            best = (float(ll[k]), cands[k])
        combined = centre.copy()
        for i in range(d):
            rows = np.r_[0, 1 + i * len(offsets) + np.arange(len(offsets))]
            combined[i] = cands[rows[np.argmax(ll[rows])], i]
        # Each coordinate moves to its best grid value; the combination is the next pass's
        # centre (evaluated there); the best point seen is what is returned.
        centre = combined
        span *= cfg.shrink
    ll = (yield centre[None])[0]
    evaluations += 1
    if ll < best[0]:
        centre, ll = best[1], best[0]
    return {"theta": (10.0**centre).tolist(), "loglik": float(ll), "evaluations": evaluations}


def _padded(discs: list[Discrete]) -> Discrete:
    """The candidates of several models in one Discrete, each state padded with zero states
    (F, Q, C, P0 zero there: they stay exactly 0 and add nothing to S or the likelihood)."""
    n = max(d.F.shape[-1] for d in discs)

    def pad(a, rows):
        out = np.zeros((len(a), rows, n))
        out[:, : a.shape[1], : a.shape[2]] = a
        return out

    fields = (("F", n), ("Q", n), ("C", 3), ("P0", n))
    return Discrete(*(np.concatenate([pad(getattr(d, f), r) for d in discs]) for f, r in fields))


def _run(ascents: dict, pm, dt, airspeed, prior) -> dict:
    """Drive the models' ascents in lockstep: each round one filter over all their candidates
    (the per-step cost is numpy call overhead, so 3 models cost ~1 filter, not 3)."""
    results, cands = {}, {m: next(g) for m, g in ascents.items()}
    while cands:
        names = list(cands)
        discs = [discretise(m, 10.0 ** cands[m], dt, airspeed, prior) for m in names]
        ll = innovation_loglik_sequential(_padded(discs), pm)
        parts = np.split(ll, np.cumsum([len(cands[m]) for m in names])[:-1])
        cands = {}
        for m, part in zip(names, parts, strict=True):
            try:
                cands[m] = ascents[m].send(part)
            except StopIteration as stop:
                results[m] = stop.value
    return results


def maximise(model, start, pm, dt, airspeed, prior, cfg: TuningConfig) -> dict:
    """Coordinate-grid ascent of one model's log-likelihood in log10 parameters (see module):
    {theta, loglik, evaluations}."""
    return _run({model: _ascent(model, start, cfg)}, pm, dt, airspeed, prior)[model]


def tune(pm: PseudoMeasurements, dt: float, airspeed: float, prior: Prior, cfg: TuningConfig):
    """Best model and parameters by BIC; returns (model, theta, table of every model)."""
    n_data = 3 * int(pm.ok.sum())
    table = {}
    ascents = {m: _ascent(m, cfg.start[m], cfg) for m in cfg.models}
    found = _run(ascents, pm, dt, airspeed, prior)
    for model in cfg.models:
        res = found[model]
        k = len(parameter_names(model))
        res["bic_score"] = res["loglik"] - 0.5 * k * np.log(max(n_data, 1))
        res["parameters"] = dict(zip(parameter_names(model), res["theta"], strict=True))
        table[model] = res
    model = max(table, key=lambda m: table[m]["bic_score"])
    return model, np.array(table[model]["theta"]), table
