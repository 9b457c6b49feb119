"""A Cramer-Rao bound: how well any estimator could know the mean wind from the accelerometer.

For a constant wind seen through z_n = g(x_n, u_n, w) + xi_n with xi ~ N(0, sigma^2 I), the
Fisher information over a window is I = sum_n J_n^T J_n / sigma^2 (J_n = dg/dw at the truth), and
no unbiased estimate of the mean wind has a standard deviation below sqrt(diag(I^-1)).  The
report sets the paper's error bars beside it: a bar below the bound cannot be met with that
much sensor noise, whatever the estimator.
"""

from __future__ import annotations

import numpy as np
import torch

from ..estimation.nn_model import network_model, wind_jacobian
from .metrics import window_mask


def mean_wind_bound(coefs, params, log, window, accel_sigma: float) -> dict:
    mask = window_mask(log.t, window)
    x = torch.as_tensor(log.state_true[mask])
    u = torch.as_tensor(log.controls[mask])
    w = torch.as_tensor(log.wind_true[mask])
    model = network_model(params, coefs)
    _, J = wind_jacobian(model, x, u, w)
    info = torch.einsum("nki,nkj->ij", J, J).numpy()
    cov1 = np.linalg.inv(info)  # bound for sigma = 1
    per_sample = np.sqrt(np.diag(np.linalg.inv(info / mask.sum())))
    return {
        "accel_sigma_mps2": accel_sigma,
        "mean_wind_std_mps": (accel_sigma * np.sqrt(np.diag(cov1))).tolist(),
        "per_sample_std_mps": (accel_sigma * per_sample).tolist(),
        "samples": int(mask.sum()),
    }
