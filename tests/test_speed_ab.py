"""scripts/speed_ab.py refuses what is not a checkout before it starts any timing run."""

from __future__ import annotations

import importlib.util

import pytest

from rotorwind.paths import ROOT

SCRIPT = ROOT / "scripts" / "speed_ab.py"


def _module():
    spec = importlib.util.spec_from_file_location("speed_ab", SCRIPT)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_usage_without_arguments():
    with pytest.raises(SystemExit, match="speed_ab.py OLD_CHECKOUT"):
        _module().main([])


def test_not_a_checkout_is_named(tmp_path):
    with pytest.raises(SystemExit, match=f"{tmp_path} is not a rotorwind checkout"):
        _module().main([str(tmp_path)])
