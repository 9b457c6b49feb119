"""The single-flight simulator's RK4 loop, compiled (numba; issue 14).

`simulate.simulate` integrates the closed loop x' = f(x, u_ref - Gamma dx, w) with the law at
every RK4 stage.  For the analytic vehicle under `lqr.StabilityAugmentation` the whole loop
runs here: the kernel's scalar right-hand side (`vehicle.kernel.evaluate_floats`), the law
u = u_ref - Gamma (x - x_ref) summed in the order of `StabilityAugmentation.law`, the altitude
shear of `wind.ShearWind`, the envelope checks and the drift test of the gain rescheduling.
What needs Python stops the loop and is done there: a gain redesign (scipy's Riccati solver,
then the loop goes on from the same step), an envelope error (raised with the Python loop's
message), a progress update (the loop pauses every `PAUSE_STEPS`).  The arithmetic is the
Python loop's, operation for operation, so the two give the same flight (tests/test_sim_loop.py).

numba's on-disk cache of `run` is keyed by this file alone: after an edit of the kernel's
functions (vehicle/kernel.py) a stale `run` would still hold the old ones.  The flight test
above then fails (the Python loop calls the recompiled kernel); touch this file to rebuild.
"""

from __future__ import annotations

import math

import numpy as np

from ..jit import jit, numba
from ..vehicle.kernel import Constants, evaluate_floats

# why `run` stopped
DONE, PAUSE, REDESIGN, NON_FINITE, ATTITUDE, AIRSPEED = range(6)
PAUSE_STEPS = 500  # steps between progress updates (the Python loop's bar moves every 500)
# shear modes (wind.ShearWind): none, power law, linear gradient
NO_SHEAR, POWER_SHEAR, LINEAR_SHEAR = range(3)


@jit
def _law(gain, xr, ur, x, out):
    """out = u_ref - Gamma (x - x_ref), each row summed left to right from 0 (as the law's
    `sum(map(mul, g, dx))`)."""
    for i in range(4):
        acc = 0.0
        for j in range(9):
            acc += gain[i, j] * (x[j] - xr[j])
        out[i] = ur[i] - acc


@jit
def _wind(w, x, mode, shear, out):
    """The stage's wind: the time-sampled w (3) plus the shear at the stage state's altitude
    -x[11]; shear = (h_ref, exponent, ref (3), gradient (3))."""
    if mode == NO_SHEAR:
        for i in range(3):
            out[i] = w[i]
        return
    h = -x[11]
    if mode == POWER_SHEAR:
        f = (max(h, 0.0) / shear[0]) ** shear[1]
        for i in range(3):
            out[i] = w[i] + shear[2 + i] * f
    else:
        dh = h - shear[0]
        for i in range(3):
            out[i] = w[i] + (shear[2 + i] + shear[5 + i] * dh)


@jit
def _stage(c, base, h, k, xs, gain, xr, ur, w, mode, shear, us, ws, li):
    """x_dot at the stage state xs = base + h k (written into xs); returns (x_dot, root)."""
    for i in range(12):
        xs[i] = base[i] + h * k[i]
    _law(gain, xr, ur, xs, us)
    _wind(w, xs, mode, shear, ws)
    xdot, _, _, li = evaluate_floats(c, xs, us, ws, li, False)
    return xdot, li


@jit
def _envelope(x, max_att):
    """NON_FINITE / ATTITUDE where the state fails `simulate._check_finite`, else DONE."""
    for i in range(12):
        if not math.isfinite(x[i]):
            return NON_FINITE
    if abs(x[3]) > max_att or abs(x[4]) > max_att:
        return ATTITUDE
    return DONE


@jit
def _drift(x, x_lin, scale):
    """The rescheduling test's max_i |x_i - x_lin_i| / scale_i over u..r."""
    d = 0.0
    for i in range(9):
        d = max(d, abs(x[i] - x_lin[i]) / scale[i])
    return d


@jit
def run(c, x, n0, pause, n_steps, dt, every, loop, law, winds, shear, li, logs):  # noqa: C901
    """Steps n0, n0 + 1, ... of `simulate`'s loop on x (12, updated in place) until step
    `pause` (not started; not when pause == n0) or the end (step n_steps logged, not
    integrated).  loop = (max attitude [rad], airspeed lo, hi [m/s], drift threshold,
    skip_drift: 1 to skip the first step's drift test after a redesign); law = (Gamma (4, 9),
    x_lin (9), scale (9), x_ref (3, S, 9), u_ref (3, S, 4): the references at each step's
    start, middle and end, S = 1 for a fixed trim); winds = (wind_half (2 n_steps + 1, 3), the
    left limits at the steps' ends (n_steps, 3)); shear = (mode, params (8)); li: the inflow's
    warm start (NaN: none); logs = (t, state, state_dot, controls, wind, accel, aux), a row per
    logged step.  Returns (step, code, li, airspeed): where it
    stopped (a step not yet started, or the step whose check failed) and why."""
    max_att, v_lo, v_hi, threshold, skip = loop
    gain, x_lin, scale, xr_t, ur_t = law
    mode, sp = shear
    wind, ends = winds
    t_log, s_log, d_log, u_log, w_log, a_log, aux_log = logs
    moving = xr_t.shape[1] > 1
    h2, h6 = dt / 2, dt / 6
    u, us, w1, ws = np.empty(4), np.empty(4), np.empty(3), np.empty(3)
    xs = np.empty(12)  # the stage state (each stage's x_dot is taken before the next)
    n = n0
    while True:
        if n == pause and n != n0:
            return n, PAUSE, li, 0.0
        t = n * dt
        code = _envelope(x, max_att)
        if code != DONE:
            return n, code, li, 0.0
        if not (skip and n == n0) and _drift(x, x_lin, scale) > threshold:
            return n, REDESIGN, li, 0.0
        s = n if moving else 0
        _law(gain, xr_t[0, s], ur_t[0, s], x, u)
        _wind(wind[2 * n], x, mode, sp, w1)
        k1, acc, aux, li = evaluate_floats(c, x, u, w1, li, True)
        if not (v_lo <= aux[4] <= v_hi):
            return n, AIRSPEED, li, aux[4]
        if n % every == 0:
            row = n // every
            t_log[row] = t
            for i in range(12):
                s_log[row, i] = x[i]
                d_log[row, i] = k1[i]
            for i in range(4):
                u_log[row, i] = u[i]
            for i in range(3):
                w_log[row, i] = w1[i]
                a_log[row, i] = acc[i]
            for i in range(6):
                aux_log[row, i] = aux[i]
        if n == n_steps:
            return n, DONE, li, 0.0
        wm = wind[2 * n + 1]
        xr, ur = xr_t[1, s], ur_t[1, s]
        k2, li = _stage(c, x, h2, k1, xs, gain, xr, ur, wm, mode, sp, us, ws, li)
        k3, li = _stage(c, x, h2, k2, xs, gain, xr, ur, wm, mode, sp, us, ws, li)
        xr, ur = xr_t[2, s], ur_t[2, s]
        k4, li = _stage(c, x, dt, k3, xs, gain, xr, ur, ends[n], mode, sp, us, ws, li)
        for i in range(12):
            x[i] = x[i] + h6 * (k1[i] + 2 * k2[i] + 2 * k3[i] + k4[i])
        n += 1


def warm_up() -> bool:
    """Compile `run` and the float kernel (or load them from numba's on-disk cache) for the
    types `simulate` passes, on dummy inputs; the test suite does this before its workers
    start.  Returns whether numba is there."""
    if numba is None:
        return False
    c = Constants(*(6 if f == "iterations" else 1.0 for f in Constants._fields))
    z = np.zeros
    x = z(12)
    law = (z((4, 9)), z(9), np.ones(9), z((3, 1, 9)), z((3, 1, 4)))
    logs = (z(1), z((1, 12)), z((1, 12)), z((1, 4)), z((1, 3)), z((1, 3)), z((1, 6)))
    run(c, x, 0, 1, 1, 0.01, 1, (1.0, 0.0, 1.0, 1.0, 0), law, (z((3, 3)), z((1, 3))),
        (NO_SHEAR, z(8)), math.nan, logs)  # fmt: skip
    evaluate_floats(c, (0.0,) * 12, (0.0,) * 4, (0.0,) * 3, math.nan, False)
    return True
