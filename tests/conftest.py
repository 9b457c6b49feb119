"""Suite-wide collection order: the files with long tests first, the longest of them first.

`make test` runs on two xdist workers and its wall time is the slower worker's.  A minute-long
end-to-end test picked up last leaves the other core idle for that minute; started first, the
short tests fill in around it (longest-processing-time-first scheduling).  The `slow` mark names
the long end-to-end tests; LONGEST_FIRST names the files whose single tests run longest (the
durations of a `make test`, slowest first), which start before the other slow files.  Whole
files move, in their collection order, and inside a file the order is kept, so a module-scoped
fixture is built no more often than before; the order is the same in every worker (xdist
requires that).  Under `--dist loadgroup` the xdist_group units holding several tests are
handed out before the single tests, whatever this order.
"""

from __future__ import annotations

import subprocess
import sys

import pytest

# the longest single tests of `make test` on 2 (nearly idle) workers at 10c4af8
# (seconds): vehicle pipeline 54, damaged logs 45, submitit sweep 42, amax and Monte Carlo
# sweeps 37 / 36, evaluate end to end 37, wheel and user case 32 / 29, two widths 31, envelope 28
LONGEST_FIRST = (
    "test_user_vehicle.py",
    "test_robustness.py",
    "test_cluster_path.py",
    "test_sweeps.py",
    "test_evaluation.py",
    "test_packaging.py",
    "test_width_sweep.py",
    "test_envelope.py",
)


def pytest_configure(config):
    """One torch thread in the processes that run tests, as every script runs
    (tasks.common.setup_torch): the ops are tiny, and two workers of two threads each on the
    2-core machine spin against each other (three test files: 96-105 -> 66-89 CPU-s, wall
    92-109 -> 68-69 s).  The xdist controller runs no test and does not import torch; it
    compiles the numba kernels once before the workers start (each module's `warm_up`, no
    torch; ~3 s when numba's on-disk cache holds them), so that the workers and the scripts
    they start load them instead of each compiling them (~80 s of compiling on a clean
    clone: the VT's here, the EKF's, the Kalman recursions' and the simulator's in a second process
    beside it, on the other core)."""
    if not hasattr(config, "workerinput"):
        from rotorwind.estimation import vt_kernel

        code = (
            "from rotorwind.estimation import ekf_kernel as e, kalman_kernel as k\n"
            "from rotorwind.flight import sim_loop as s\n"
            "e.warm_up(); k.warm_up(); s.warm_up()"
        )
        helper = subprocess.Popen([sys.executable, "-c", code])
        vt_kernel.warm_up()
        if helper.wait():
            raise RuntimeError("the numba warm-up of ekf_kernel, kalman_kernel and sim_loop failed")
    if getattr(config.option, "numprocesses", None) and not hasattr(config, "workerinput"):
        return
    import torch

    torch.set_num_threads(1)


@pytest.fixture(autouse=True)
def _one_torch_thread():
    """Back to one thread after a test that set more (an in-process training: threads=2)."""
    yield
    torch = sys.modules.get("torch")
    if torch is not None and torch.get_num_threads() != 1:
        torch.set_num_threads(1)


def _rank(item, heavy) -> int:
    """0, 1, ... for the LONGEST_FIRST files, then the other slow files, then the rest."""
    if item.path.name in LONGEST_FIRST:
        return LONGEST_FIRST.index(item.path.name)
    return len(LONGEST_FIRST) + (item.path not in heavy)


def pytest_collection_modifyitems(session, config, items):
    """Stable sort: the LONGEST_FIRST files, the other files holding a `slow` test, the rest."""
    heavy = {item.path for item in items if item.get_closest_marker("slow") is not None}
    items.sort(key=lambda item: _rank(item, heavy))
