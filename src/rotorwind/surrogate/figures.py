"""Diagnostic figures of the coefficient networks (TensorBoard `add_figure`, reports).

- `slice_figure`: network (dashed) against the analytic model (solid) along alpha at several k
  (shroud) or gamma (rotor), one panel per coefficient.
- `error_map_figure`: |network - analytic| in % of the coefficient's max |analytic| over the
  dense held-out grid of the box, one panel per coefficient.
"""

from __future__ import annotations

import math

import matplotlib

matplotlib.use("Agg")  # figures are only ever rendered to files / TensorBoard

import matplotlib.pyplot as plt  # noqa: E402
import torch  # noqa: E402

SECOND_LABEL = {"k": "k", "gamma": r"$\gamma$"}
DPI = 80  # TensorBoard images of ~960 x 520 px (a layout engine would cost seconds per figure)


def slice_figure(group, names, second, alpha, seconds, analytic_fn, network_fn):
    """analytic_fn / network_fn: (n, 2) physical inputs -> (n, 6) coefficients."""
    fig, axes = plt.subplots(2, 3, figsize=(12, 6.5), dpi=DPI)
    cmap = plt.get_cmap("viridis")
    with torch.no_grad():
        for j, s in enumerate(seconds):
            x = torch.stack([alpha, torch.full_like(alpha, s)], -1)
            ya, yn = analytic_fn(x), network_fn(x)
            color = cmap(j / max(len(seconds) - 1, 1))
            for i, ax in enumerate(axes.flat):
                deg = alpha * (180.0 / math.pi)
                ax.plot(
                    deg,
                    ya[:, i],
                    color=color,
                    lw=1.5,
                    label=f"{SECOND_LABEL.get(second, second)}={s:.3g}",
                )
                ax.plot(deg, yn[:, i], color=color, lw=1.0, ls="--")
    for i, ax in enumerate(axes.flat):
        ax.set_title(names[i])
        ax.set_xlabel(r"$\alpha$ [deg]")
        ax.grid(alpha=0.3)
    axes.flat[0].legend(fontsize=7, title="solid: analytic, dashed: NN", title_fontsize=7)
    fig.suptitle(f"{group} coefficients along alpha")
    fig.subplots_adjust(left=0.06, right=0.98, bottom=0.08, top=0.9, wspace=0.3, hspace=0.35)
    return fig


def error_map_figure(group, names, second, x_grid, err_pct, n):
    """x_grid (n*n, 2) physical grid (alpha-major); err_pct (6, n*n) in % of max |analytic|."""
    fig, axes = plt.subplots(2, 3, figsize=(12, 6.5), dpi=DPI)
    a = x_grid[:, 0].reshape(n, n) * (180.0 / math.pi)
    b = x_grid[:, 1].reshape(n, n)
    for i, ax in enumerate(axes.flat):
        e = err_pct[i].reshape(n, n)
        im = ax.pcolormesh(b.numpy(), a.numpy(), e.numpy(), shading="auto", cmap="magma")
        fig.colorbar(im, ax=ax, label="% of max |analytic|")
        ax.set_title(f"{names[i]}  max {float(e.max()):.3g} %")
        ax.set_xlabel(SECOND_LABEL.get(second, second))
        ax.set_ylabel(r"$\alpha$ [deg]")
    fig.suptitle(f"{group}: |NN - analytic| over the box (held-out grid)")
    fig.subplots_adjust(left=0.06, right=0.97, bottom=0.08, top=0.9, wspace=0.35, hspace=0.35)
    return fig


def close(fig) -> None:
    plt.close(fig)
