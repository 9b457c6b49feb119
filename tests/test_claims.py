"""Issue 13.3: the refresh claim's "converged" is the paper's accuracy bar on the final-window
mean error (not rmse < 1 m/s), and its table names the final window the jobs used."""

from __future__ import annotations

import json

import pytest
import yaml

from rotorwind.experiments.claims import converged, convergence_bar, refresh_rows, refresh_table
from rotorwind.paths import CONF_DIR

PAPER = yaml.safe_load((CONF_DIR / "paper" / "numbers.yaml").read_text())


def _entry(final, peak=(2.0, 1.0, 1.5), rmse=(0.5, 0.7, 0.4), window=(30.0, 35.0)):
    return {
        "diagnostics": {"refreshes": 3},
        "wall_time_s": 1.0,
        "rmse_mps": list(rmse),
        "max_abs_err_mps": [1.0, 1.0, 1.0],
        "final_mean_err_mps": list(final),
        "final_window_s": list(window),
        "peak_abs_true_mps": list(peak),
    }


def test_convergence_bar_is_the_papers_ekf_accuracy():
    assert convergence_bar("case3", _entry([0, 0, 0]), PAPER) == [0.06] * 3  # Table 3 bar
    # case 4: 5 % of each component's peak |truth|
    assert convergence_bar("case4", _entry([0, 0, 0]), PAPER) == pytest.approx([0.1, 0.05, 0.075])
    assert convergence_bar("case2", _entry([0, 0, 0]), PAPER) is None


def test_converged_against_the_bar_not_the_rmse():
    # the committed noisy case-3 run: rmse 0.48-0.75 m/s (< 1, "converged" before) but the
    # final v_g error -0.146 m/s is outside the paper's 0.06 m/s
    assert converged("case3", _entry([-0.042, -0.146, -0.044]), PAPER) is False
    assert converged("case3", _entry([0.05, -0.059, 0.0]), PAPER) is True
    assert converged("case4", _entry([0.099, 0.049, -0.074]), PAPER) is True
    assert converged("case4", _entry([0.0, 0.051, 0.0]), PAPER) is False
    assert converged("case3", _entry([0.0, 0.0, 0.0], rmse=(float("nan"), 0, 0)), PAPER) is False


def test_refresh_rows_and_header_from_a_sweep_folder(tmp_path):
    for value, final in ((0.05, [0.01, -0.02, 0.0]), (0.5, [0.3, 0.0, 0.0])):
        job = tmp_path / f"ekf.refresh_threshold={value}"
        (job / ".hydra").mkdir(parents=True)
        (job / ".hydra" / "overrides.yaml").write_text(f"- ekf.refresh_threshold={value}\n")
        res = {"cases": {"case3": {"ekf": _entry(final, window=(32.0, 35.0))}}}
        (job / "results.json").write_text(json.dumps(res))
    from rotorwind.experiments.claims import load_sweep

    rows = refresh_rows(load_sweep(tmp_path, "ekf.refresh_threshold"))
    assert [r["case3"]["converged"] for r in rows] == [True, False]
    text = refresh_table(rows)
    assert "final error, last 3 s" in text and "last 5 s" not in text
    assert "| 5 | 3 | 1.00 | 0.500, 0.700, 0.400 | 0.010, -0.020, 0.000 | yes |" in text
    assert "| 50 | 3 |" in text and text.splitlines()[3].endswith("| no |")
