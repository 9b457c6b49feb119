"""Issue 13.3: the benchmark's config defines every key bench() reads (no `train` option that
could only crash on a missing `train_cfg`), and the paper's EKF/VT ratio it records."""

from __future__ import annotations

import ast

from hydra import compose, initialize_config_dir

from rotorwind.paths import CONF_DIR, ROOT


def test_bench_config_has_what_bench_reads():
    with initialize_config_dir(config_dir=str(CONF_DIR), version_base=None):
        cfg = compose("bench")
    assert "train" not in cfg and "train_cfg" not in cfg
    assert list(cfg.paper.timing.ekf_over_vt) == [2.0, 3.0]  # paper: VT 2-3x faster than KF
    # every top-level cfg["key"] / cfg.get("key") in bench() exists in the composed config
    tree = ast.parse((ROOT / "src/rotorwind/evaluation/bench.py").read_text())
    keys = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Subscript) and getattr(node.value, "id", None) == "cfg":
            keys.add(node.slice.value)
        if (
            isinstance(node, ast.Call)
            and isinstance(node.func, ast.Attribute)
            and node.func.attr == "get"
            and getattr(node.func.value, "id", None) == "cfg"
        ):
            keys.add(node.args[0].value)
    assert keys and keys <= set(cfg), sorted(keys - set(cfg))


def test_bench_goals_are_the_issues():
    with initialize_config_dir(config_dir=str(CONF_DIR), version_base=None):
        cfg = compose("bench")
    assert {"vt", "ekf", "ekf_accel", "smoother"} <= set(cfg)
    g = cfg.goals  # issue 14's table
    assert (g.sim_s, g.vt_s, g.ekf_s, g.ekf_over_vt_min) == (1.0, 0.25, 1.0, 3.0)
    assert (g.vt_batch_flight_steps_per_s, g.sim_batch_flight_steps_per_s) == (250000, 100000)


def test_floor_networks_equal_the_torch_networks():
    """The VT floor's numpy forward and VJP are the coefficient set's networks (same weights,
    same equations) to round-off: measured max difference 4e-16."""
    import numpy as np
    import torch

    from rotorwind.estimation.nn_model import FORCE_OUTPUTS
    from rotorwind.evaluation.vt_floor import forward_vjp, numpy_networks
    from rotorwind.surrogate.export import load_coefficient_set

    coefs = load_coefficient_set()
    rng = np.random.default_rng(0)
    for group in ("rotor", "shroud"):
        net = numpy_networks(coefs, group)
        for _ in range(5):
            x = rng.uniform([-0.5, 0.0], [0.5, 0.3])
            v = rng.standard_normal(6)
            y, gx = forward_vjp(net, x, v)
            xt = torch.tensor(x, requires_grad=True)
            yt = coefs._evaluate_reference(group, xt[0], xt[1], FORCE_OUTPUTS)
            (gt,) = torch.autograd.grad(yt, xt, torch.tensor(v))
            assert np.abs(y - yt.detach().numpy()).max() <= 1e-12
            assert np.abs(gx - gt.numpy()).max() <= 1e-12


def test_machine_record():
    from rotorwind.evaluation.bench import machine

    m = machine()
    assert m["cpu_count"] >= 1 and m["torch_threads"] >= 1
    assert {"processor", "cpu_model", "torch"} <= set(m)


def test_printed_keys_are_written():
    """Every figure scripts/bench.py prints is a key bench() writes (a renamed key made the
    script fail after the whole bench had run)."""
    import re
    from pathlib import Path

    root = Path(__file__).resolve().parents[1]
    script = (root / "scripts" / "bench.py").read_text()
    source = (root / "src" / "rotorwind" / "evaluation" / "bench.py").read_text()
    printed = set(re.findall(r"r\['([a-z_]+)'\]", script))
    timed = {f"{name}_s" for name in ("vt", "ekf", "ekf_accel", "smoother")}  # f"{name}_s"
    assert len(printed) > 10
    missing = {k for k in printed - timed if f'"{k}"' not in source}
    assert not missing, missing


def test_runs_are_interleaved_and_each_gets_its_median():
    """The figures are timed in turn (A B C, C B A, A B C), each its median of `repeats`."""
    from rotorwind.evaluation.bench import _interleaved_medians

    order = []

    class _Bar:
        def update(self, n):
            pass

    runs = {k: (lambda k=k: order.append(k)) for k in "ABC"}
    out = _interleaved_medians(runs, 3, _Bar())
    assert order == list("ABCCBAABC")
    assert set(out) == set("ABC") and all(v >= 0 for v in out.values())
