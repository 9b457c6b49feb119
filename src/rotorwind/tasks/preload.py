"""What the script server (`forked`) imports once, before it forks a process per script: the
libraries every script imports and the compiled kernels, loaded from numba's cache (or
compiled there once).  Nothing here runs a torch op or starts a thread (a fork copies only
the calling thread)."""

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")  # as the scripts: before numpy's BLAS starts

import hydra  # noqa: E402, F401
import lightning  # noqa: E402, F401
import matplotlib.pyplot  # noqa: E402, F401
import omegaconf  # noqa: E402, F401
import scipy.integrate  # noqa: E402, F401
import scipy.signal  # noqa: E402, F401
import scipy.stats  # noqa: E402, F401
import torch  # noqa: E402, F401

import rotorwind.estimation.factory  # noqa: E402, F401
import rotorwind.evaluation.evaluate  # noqa: E402, F401
import rotorwind.flight.run  # noqa: E402, F401
from rotorwind.estimation import ekf_kernel, kalman_kernel, vt_kernel  # noqa: E402
from rotorwind.flight import sim_loop  # noqa: E402

for _kernel in (vt_kernel, ekf_kernel, kalman_kernel, sim_loop):
    _kernel.warm_up()
