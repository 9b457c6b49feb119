"""Run one of scripts/ as a user would: a fresh interpreter, the real Hydra entry point."""

from __future__ import annotations

import os
import subprocess
import sys

from rotorwind.paths import ROOT


def run_script(name: str, *args: str, cwd=ROOT, timeout: float = 300):
    """`python scripts/<name>.py args...` in cwd; the CompletedProcess (text output)."""
    env = {**os.environ, "OPENBLAS_NUM_THREADS": "1"}
    cmd = [sys.executable, str(ROOT / "scripts" / f"{name}.py"), *args]
    return subprocess.run(cmd, cwd=cwd, env=env, capture_output=True, text=True, timeout=timeout)
