"""Estimated against true wind, one panel per component (paper style: true dotted, VT solid,
EKF dashed)."""

from __future__ import annotations

from pathlib import Path

from ..flight.figures import plt, save_figure

STYLE = {
    "truth": dict(ls=":", color="k", lw=1.5),
    "vt": dict(ls="-", color="C0", lw=1.2),
    "ekf": dict(ls="--", color="C3", lw=1.2),
}
LABELS = ("u_g [m/s]", "v_g [m/s]", "w_g [m/s]")


def wind_figure(t, truth, estimates: dict, path: Path, title: str = "", extra_panels=()) -> Path:
    """truth: (N, 3) or None; estimates: name -> (N, 3); extra_panels: (label, series) pairs."""
    n = 3 + len(extra_panels)
    fig, ax = plt.subplots(n, 1, figsize=(7.5, 2.1 * n + 0.6), sharex=True)
    for k, (label, series) in enumerate(extra_panels):
        ax[k].plot(t, series, color="k", lw=1)
        ax[k].set_ylabel(label)
    for i in range(3):
        a = ax[len(extra_panels) + i]
        if truth is not None:
            a.plot(t, truth[:, i], label="true", **STYLE["truth"])
        for name, w in estimates.items():
            a.plot(t, w[:, i], label=name.upper(), **STYLE.get(name, {}))
        a.set_ylabel(LABELS[i])
    for a in ax:
        a.grid(alpha=0.3)
    ax[len(extra_panels)].legend(loc="best", fontsize=8, ncol=3)
    ax[-1].set_xlabel("t [s]")
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    return save_figure(fig, path)
