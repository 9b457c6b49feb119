"""Figure of a flight: altitude, speed, attitude, controls and wind against time."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from ..atomic import atomic_write  # noqa: E402
from .log import FlightLog  # noqa: E402


def save_figure(fig, path: Path) -> Path:
    """PNG written atomically, figure closed."""
    atomic_write(path, lambda fh: fig.savefig(fh, format="png", dpi=110))
    plt.close(fig)
    return path


def flight_figure(log: FlightLog, path: Path) -> Path:
    x = log.state_true if log.state_true is not None else log.state
    t = log.t
    fig, ax = plt.subplots(5, 1, figsize=(8, 11), sharex=True)
    ax[0].plot(t, -x[:, 11])
    ax[0].set_ylabel("altitude [m]")
    ax[1].plot(t, np.linalg.norm(x[:, :3], axis=1))
    ax[1].set_ylabel("speed [m/s]")
    for i, name in zip((3, 4, 5), ("phi", "theta", "psi"), strict=True):
        ax[2].plot(t, np.degrees(x[:, i]), label=name)
    ax[2].set_ylabel("attitude [deg]")
    ax[2].legend(loc="best", fontsize=8)
    for i, name in enumerate(("dA", "dB", "dC", "dP")):
        ax[3].plot(t, np.degrees(log.controls[:, i]), label=name)
    ax[3].set_ylabel("controls [deg]")
    ax[3].legend(loc="best", fontsize=8, ncol=4)
    if log.wind_true is not None:
        for i, name in enumerate(("ug", "vg", "wg")):
            ax[4].plot(t, log.wind_true[:, i], label=name)
        ax[4].legend(loc="best", fontsize=8, ncol=3)
    ax[4].set_ylabel("wind NED [m/s]")
    ax[4].set_xlabel("t [s]")
    for a in ax:
        a.grid(alpha=0.3)
    fig.suptitle(f"flight {log.meta.get('case', '')}")
    fig.tight_layout()
    return save_figure(fig, path)
