"""Issue 13.5: the wind figure is readable with the paper's noise: truth on top, one colour and
weight per estimator, an error column, +-2 sigma bands, titles that fit."""

from __future__ import annotations

import numpy as np
import pytest
from matplotlib.collections import PolyCollection

import rotorwind.estimation.figures as figures
from rotorwind.estimation.figures import short_title, styles, wind_figure


@pytest.fixture
def drawn(monkeypatch):
    """The figure wind_figure would save (and the path, unchanged)."""
    got = {}

    def keep(fig, path):
        got["fig"] = fig
        return path

    monkeypatch.setattr(figures, "save_figure", keep)
    return got


def _series(n=200, seed=0):
    t = np.arange(n) * 0.1
    truth = np.stack([np.ones(n), np.zeros(n), -np.ones(n)], axis=1)
    rng = np.random.default_rng(seed)
    return t, truth, {"vt": truth + 0.05, "ekf": truth + rng.normal(0, 1.0, truth.shape)}


def test_truth_on_top_and_error_column(drawn, tmp_path):
    t, truth, est = _series()
    std = {"vt": np.full_like(truth, 0.1)}
    wind_figure(t, truth, est, tmp_path / "f.png", title="case 3", std=std)
    axes = drawn["fig"].axes
    assert len(axes) == 6  # (value, error) per component
    value, error = axes[0], axes[1]
    lines = {ln.get_label(): ln for ln in value.get_lines()}
    assert max(ln.get_zorder() for ln in value.get_lines()) == lines["true"].get_zorder()
    assert lines["VT"].get_linewidth() > lines["EKF"].get_linewidth()
    assert lines["VT"].get_color() != lines["EKF"].get_color()
    # error column: estimate - truth, rmse in the label (VT: exactly 0.05)
    err = {ln.get_label(): ln for ln in error.get_lines() if "rmse" in ln.get_label()}
    np.testing.assert_allclose(err["VT rmse 0.05"].get_ydata(), 0.05)
    # one +-2 sigma band for the VT in each panel, 0.4 m/s wide
    bands = [c for c in value.collections if isinstance(c, PolyCollection)]
    assert len(bands) == 1
    ys = bands[0].get_paths()[0].vertices[:, 1]
    assert ys.max() - ys.min() == pytest.approx(0.4)


def test_without_truth_one_column_and_extra_panels(drawn, tmp_path):
    t, _, est = _series()
    wind_figure(t, None, est, tmp_path / "f.png", extra_panels=(("speed", t),))
    assert len(drawn["fig"].axes) == 4


def test_titles_wrap_and_shorten():
    long = "case2 (paper sensors): " + "a description that goes on " * 20
    out = short_title(long, width=60)
    assert len(out.splitlines()) == 2
    assert all(len(line) <= 60 for line in out.splitlines()) and out.endswith("[...]")
    assert short_title("case 1") == "case 1"


def test_every_estimator_its_own_colour():
    names = ["vt", "ekf", "smoother", "ekf_accel", "vt (gap)", "ekf (gap)"]
    colours = [s["color"] for s in styles(names).values()]
    assert len(set(colours)) == len(names)
