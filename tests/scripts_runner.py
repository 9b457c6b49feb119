"""Run one of scripts/ as a user would: the real Hydra entry point in its own process, forked
from a server that has the imports done (`rotorwind.tasks.forked`: ~7-9 CPU-s a run less
than a fresh interpreter; the packaging tests still start fresh interpreters)."""

from __future__ import annotations

import os

from rotorwind.paths import ROOT
from rotorwind.tasks import forked


def run_script(name: str, *args: str, cwd=ROOT, timeout: float = 300):
    """`python scripts/<name>.py args...` in cwd; the CompletedProcess (text output)."""
    env = {**os.environ, "OPENBLAS_NUM_THREADS": "1"}
    return forked.run(ROOT / "scripts" / f"{name}.py", args, cwd=cwd, env=env, timeout=timeout)
