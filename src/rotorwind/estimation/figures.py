"""Estimated against true wind: one row per component, the estimate beside its error.

Readable with the paper's noise: the truth is drawn last (on top, black), each estimator has
its own colour and line weight (the noisy EKF thin and translucent, the VT heavier), and the
right-hand column shows estimate - truth with each estimator's rmse in the legend, so that an
estimator whose trace would hide the others can still be read.  An optional per-estimator
standard deviation draws a +-2 sigma band.
"""

from __future__ import annotations

import textwrap
from pathlib import Path

import numpy as np

from ..flight.figures import plt, save_figure

TRUTH = dict(color="k", lw=0.9, ls="-", zorder=10)
STYLE = {  # estimators by name; others take the next of FALLBACK
    "vt": dict(color="C0", lw=1.7, alpha=0.95, zorder=6),
    "ekf": dict(color="C3", lw=0.7, alpha=0.55, zorder=4),
}
FALLBACK = ("C2", "C1", "C4", "C5", "C6", "C8", "C9")
LABELS = ("u_g [m/s]", "v_g [m/s]", "w_g [m/s]")
TITLE_CHARS = 95  # characters per title line at the figure's width and font size


def styles(names) -> dict:
    """name -> matplotlib line style: the fixed ones for vt/ekf, then distinct colours."""
    out, spare = {}, iter(FALLBACK)
    for name in names:
        base = name.split(" ")[0].lower()
        if base in STYLE and not any(s is STYLE[base] for s in out.values()):
            out[name] = STYLE[base]
        else:
            out[name] = dict(color=next(spare, "C7"), lw=1.1, alpha=0.85, zorder=5)
    return out


def short_title(title: str, width: int = TITLE_CHARS, lines: int = 2) -> str:
    """The title wrapped to `width` characters and cut (with '...') to `lines` lines."""
    wrapped = textwrap.wrap(" ".join(title.split()), width)
    if len(wrapped) > lines:
        wrapped = wrapped[: lines - 1] + [textwrap.shorten(" ".join(wrapped[lines - 1 :]), width)]
    return "\n".join(wrapped)


def wind_figure(
    t,
    truth,
    estimates: dict,
    path: Path,
    title: str = "",
    extra_panels=(),
    std: dict | None = None,
) -> Path:
    """Write the figure to path.

    t (N,) [s]; truth (N, 3) NED [m/s] or None (no error column); estimates: name -> (N, 3)
    [m/s]; extra_panels: (label, (N,) series) rows drawn above the wind; std: name -> (N, 3)
    standard deviation [m/s] of that estimate, drawn as a +-2 sigma band.
    """
    std = std or {}
    style = styles(estimates)
    cols = 1 if truth is None else 2
    rows = len(extra_panels) + 3
    fig = plt.figure(figsize=(6.0 * cols + 1.5, 2.0 * rows + 1.0))
    grid = fig.add_gridspec(rows, cols)
    first = None
    for k, (label, series) in enumerate(extra_panels):
        a = fig.add_subplot(grid[k, :], sharex=first)
        first = first or a
        a.plot(t, series, color="k", lw=1)
        a.set_ylabel(label)
        _finish(a)
    for i in range(3):
        row = len(extra_panels) + i
        a = fig.add_subplot(grid[row, 0], sharex=first)
        first = first or a
        _value_panel(a, t, truth, estimates, std, style, i)
        if i == 0:
            a.legend(loc="upper left", fontsize=8, ncol=len(estimates) + 1, framealpha=0.85)
        if cols == 2:
            _error_panel(
                fig.add_subplot(grid[row, 1], sharex=first), t, truth, estimates, std, style, i
            )
    for a in fig.axes[-cols:]:
        a.set_xlabel("t [s]")
    if title:
        fig.suptitle(short_title(title, int(TITLE_CHARS * cols / 2 + 30)), fontsize=10)
    fig.tight_layout()
    return save_figure(fig, path)


def _value_panel(a, t, truth, estimates, std, style, i):
    for name, w in estimates.items():
        a.plot(t, w[:, i], label=name.upper(), **style[name])
        if name in std:
            _band(a, t, w[:, i], std[name][:, i], style[name])
    if truth is not None:
        a.plot(t, truth[:, i], label="true", **TRUTH)
    a.set_ylabel(LABELS[i])
    _finish(a)


def _error_panel(a, t, truth, estimates, std, style, i):
    """estimate - truth, each estimator's rmse in its label; the y range is the 99.5th
    percentile of |error| so that a start-up transient does not flatten the rest."""
    spread = []
    for name, w in estimates.items():
        err = w[:, i] - truth[:, i]
        ok = np.isfinite(err)
        rmse = float(np.sqrt(np.mean(err[ok] ** 2))) if ok.any() else float("nan")
        a.plot(t, err, label=f"{name.upper()} rmse {rmse:.3g}", **style[name])
        if name in std:
            _band(a, t, err, std[name][:, i], style[name])
        if ok.any():
            spread.append(np.percentile(np.abs(err[ok]), 99.5))
    a.axhline(0.0, **{**TRUTH, "lw": 0.8})
    if spread and max(spread) > 0:
        a.set_ylim(-1.15 * max(spread), 1.15 * max(spread))
    a.set_ylabel(f"error {LABELS[i].split()[0]} [m/s]")
    a.legend(loc="upper right", fontsize=7, framealpha=0.85)
    _finish(a)


def _band(a, t, centre, sigma, style):
    a.fill_between(
        t,
        centre - 2 * sigma,
        centre + 2 * sigma,
        color=style["color"],
        alpha=0.18,
        lw=0,
        zorder=style.get("zorder", 5) - 1,
    )


def _finish(a):
    a.grid(alpha=0.3)
