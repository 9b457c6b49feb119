"""Figure of a flight: altitude, speed, attitude, controls and wind against time; with a flight
plan, the commanded speed, heading and climb rate against the flown ones."""

from __future__ import annotations

from pathlib import Path

import matplotlib

DPI = 110  # dots per inch of every saved figure

matplotlib.use("Agg")
# Figures are laid out at the dpi they are saved at: tight_layout's renderer is then the one
# savefig draws with, and its cached text extents are reused (~20 % of a figure's CPU time).
matplotlib.rcParams["figure.dpi"] = DPI
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.layout_engine import PlaceHolderLayoutEngine  # noqa: E402

from ..atomic import atomic_write  # noqa: E402
from .log import FlightLog  # noqa: E402
from .plan import flown, parse_plan, plan_command  # noqa: E402


def save_figure(fig, path: Path) -> Path:
    """PNG written atomically, figure closed."""
    if isinstance(fig.get_layout_engine(), PlaceHolderLayoutEngine):
        # what tight_layout leaves behind: it makes savefig draw the whole figure once more
        # (renderer disabled) before the real draw, for nothing (the PNG is byte-identical)
        fig.set_layout_engine(None)
    atomic_write(path, lambda fh: fig.savefig(fh, format="png", dpi=DPI))
    plt.close(fig)
    return path


def _flown(log: FlightLog, x: np.ndarray) -> np.ndarray:
    """(N, 3) flown speed [m/s], heading [rad], climb [m/s]; climb from the logged derivative
    when there is one, else from differenced altitude."""
    if log.state_dot_true is not None:
        return flown(x, log.state_dot_true)
    zdot = np.gradient(x[:, 11], log.t)
    xd = np.zeros_like(x)
    xd[:, 11] = zdot
    return flown(x, xd)


def _plan_axes(ax, log: FlightLog, x: np.ndarray) -> None:
    """Commanded (dashed) against flown speed, heading and climb rate on three axes."""
    t = log.t
    cmd = plan_command(parse_plan(log.meta["plan"], "meta.plan"), t)
    got = _flown(log, x)
    scale = (1.0, np.degrees(1.0), 1.0)
    labels = ("speed [m/s]", "heading [deg]", "climb [m/s]")
    for i, a in enumerate(ax):
        a.plot(t, got[:, i] * scale[i], label="flown")
        a.plot(t, cmd[:, i] * scale[i], "k--", lw=1.0, label="plan")
        a.set_ylabel(labels[i])
        a.legend(loc="best", fontsize=8)


def flight_figure(log: FlightLog, path: Path) -> Path:
    """PNG of the flight [SI units, angles in deg]; plan rows when the log's meta has a plan."""
    x = log.state_true if log.state_true is not None else log.state
    t = log.t
    has_plan = bool(log.meta.get("plan"))
    rows = 7 if has_plan else 5
    fig, ax = plt.subplots(rows, 1, figsize=(8, 2.2 * rows), sharex=True)
    ax[0].plot(t, -x[:, 11])
    ax[0].set_ylabel("altitude [m]")
    if has_plan:
        _plan_axes(ax[1:4], log, x)
    else:
        ax[1].plot(t, np.linalg.norm(x[:, :3], axis=1))
        ax[1].set_ylabel("speed [m/s]")
    k = 4 if has_plan else 2
    for i, name in zip((3, 4, 5), ("phi", "theta", "psi"), strict=True):
        if has_plan and name == "psi":
            continue  # on the heading row
        ax[k].plot(t, np.degrees(x[:, i]), label=name)
    ax[k].set_ylabel("attitude [deg]")
    ax[k].legend(loc="best", fontsize=8)
    for i, name in enumerate(("dA", "dB", "dC", "dP")):
        ax[k + 1].plot(t, np.degrees(log.controls[:, i]), label=name)
    ax[k + 1].set_ylabel("controls [deg]")
    ax[k + 1].legend(loc="best", fontsize=8, ncol=4)
    if log.wind_true is not None:
        for i, name in enumerate(("ug", "vg", "wg")):
            ax[k + 2].plot(t, log.wind_true[:, i], label=name)
        ax[k + 2].legend(loc="best", fontsize=8, ncol=3)
    ax[k + 2].set_ylabel("wind NED [m/s]")
    ax[k + 2].set_xlabel("t [s]")
    for a in ax:
        a.grid(alpha=0.3)
    fig.suptitle(f"flight {log.meta.get('case', '')}")
    fig.tight_layout()
    return save_figure(fig, path)
