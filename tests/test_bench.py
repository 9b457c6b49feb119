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
