"""Fixed-interval wind smoother (`smoother`): the best wind estimate a whole log allows.

The accelerometer-aided filter of `ekf_accel` followed by a Rauch-Tung-Striebel pass over the
log (`linear_gaussian.rts_smoother`), iterated: each pass is linearised at the previous pass's
smoothed wind, so at convergence the estimate is the MAP wind of the linearised-Gaussian model
(a Gauss-Newton iteration).  The wind model and its constants come from the log's innovation
likelihood (`likelihood_tuning`).  Returns the posterior std of each wind component in
`WindEstimate.extra["wind_std"]` (saved as `extra_wind_std`).
"""

from __future__ import annotations

from .ekf_accel import AccelFilterConfig, AccelKalmanFilter

__all__ = ["AccelFilterConfig", "WindSmoother"]


class WindSmoother(AccelKalmanFilter):
    """`smoother`: iterated RTS smoother over the accelerometer-aided filter."""

    name = "smoother"
    smooth = True
