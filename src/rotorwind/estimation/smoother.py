"""Fixed-interval wind smoother (`smoother`): the best wind estimate a whole log allows.

Stage 1 is the accelerometer-aided filter of `ekf_accel` followed by a Rauch-Tung-Striebel
pass over the log (`linear_gaussian.rts_smoother`), iterated: each pass is linearised at the
previous pass's smoothed wind (Gauss-Newton).  The wind model and its constants come from the
log's innovation likelihood (`likelihood_tuning`).

Stage 2 (``joint``) smooths the wind TOGETHER with the body states s = (u, v, w, phi, theta,
psi, p, q, r): the measured states are measurements of s (their sensor noise), the
accelerometer measures g_NN(s, u, w), and s moves by the model's own equations
s' = f_NN(s, u, w) (forces, kinematics, and the moment equations, which the accelerometer
alone does not see), each linearised at the previous pass's smoothed (s, w).  The rates'
and velocities' drift then carries information about the wind that the wind-only smoother
throws away (it treats the state's noise as white measurement noise, R = sigma_a^2 I +
J_x Sigma_x J_x^T).  The positions stay measured inputs (their noise enters R and Q, and the
noise they share is decorrelated, `linear_gaussian.decorrelate`).

Returns the posterior std of each wind component in `WindEstimate.extra["wind_std"]` (saved
as `extra_wind_std`), with a model-error std per component (``model_error_std_mps``, chosen
on the tuning set) added in quadrature.
"""

from __future__ import annotations

import numpy as np
import torch
from scipy.ndimage import uniform_filter1d

from ..errors import RotorwindError
from ..mathops import unpack
from ..vehicle.dynamics import attitude_trig, rigid_body_rhs, rotation_body_to_ned
from .accel_linearise import compiled_kernel, grad_chunks, linearise
from .ekf_accel import AccelFilterConfig, AccelKalmanFilter, JointConfig
from .linear_gaussian import TimeVarying, decorrelate, tv_smoother_compiled
from .wind_process import discretise

__all__ = ["AccelFilterConfig", "JointConfig", "WindSmoother"]

STATES = np.arange(9)  # u v w, phi theta psi, p q r: smoothed with the wind
INPUTS = np.arange(9, 12)  # x y z: measured inputs


def _grads(outputs, inputs, rows):
    """d outputs[:, k] / d inputs for k in rows: one batched reverse pass each (a sample's output
    depends on its own inputs only), stacked (N, len(rows), dim) per input."""
    g = [
        torch.autograd.grad(outputs[:, k].sum(), inputs, retain_graph=True, allow_unused=True)
        for k in rows
    ]
    return [
        torch.stack([r[i] if r[i] is not None else torch.zeros_like(inputs[i]) for r in g], 1)
        for i in range(len(inputs))
    ]


def _kinematics(model, x):
    """The rhs of u..psi without the specific force: gravity, Coriolis, Euler kinematics."""
    uu, vv, ww, phi, th, psi, p, q, r, *_ = unpack(x)
    trig = attitude_trig(phi, th, psi)
    R = rotation_body_to_ned(trig)
    zero = torch.zeros_like(uu)
    rhs = rigid_body_rhs(uu, vv, ww, p, q, r, trig, R, (zero,) * 3, (zero,) * 3, model.params)
    return torch.stack(rhs[:6], -1)


def linearise_dynamics(model, x, u, w, chunk: int = 20000, kernel: str = "auto"):
    """h = (g, f_0..8) (N, 12): specific force and the rhs of the 9 smoothed states, with
    dh/dx (N, 12, 12) and dh/dw (N, 12, 3) [numpy].  Only g and the moment rows go back
    through the load model; the kinematic rows are differentiated apart.  g's rows come from
    the compiled kernel where there is one (`accel_linearise`), else from three more reverse
    passes; the moment rows are three reverse passes of torch's model either way."""
    compiled = compiled_kernel(model, kernel) is not None
    out = []
    for sl, xx, ww in grad_chunks(x, w, chunk):
        with torch.enable_grad():
            xdot, g, _ = model.evaluate(xx, u[sl], ww)
            if compiled:  # counted once, by the torch pass above
                g, gw, gx = (
                    torch.from_numpy(a) for a in linearise(model, x[sl], u[sl], w[sl], count=False)
                )
            else:
                gx, gw = _grads(g, [xx, ww], range(3))
            mx, mw = _grads(xdot, [xx, ww], range(6, 9))
            xk = x[sl].detach().clone().requires_grad_(True)
            (kx,) = _grads(_kinematics(model, xk), [xk], range(6))
        Jx = torch.cat([gx, kx[:, :3] + gx, kx[:, 3:], mx], 1)
        Jw = torch.cat([gw, gw, torch.zeros_like(gw), mw], 1)
        h = torch.cat([g.detach(), xdot[:, : len(STATES)].detach()], 1)
        out.append((h.numpy(), Jx.numpy(), Jw.numpy()))
    return tuple(np.concatenate([o[k] for o in out]) for k in range(3))


def _bmv(A, v):
    return np.einsum("nij,nj->ni", A, v)


def joint_model(lin, disc, x_meas, z, x_bar, w_bar, ok, dt, sigma_x2, accel_sigma, jcfg):
    """The linearised state-and-wind model (`linear_gaussian.TimeVarying`) of one pass."""
    h, Jx, Jw = lin
    S, O, m = STATES, INPUTS, len(STATES)
    Fw, Qw, Cw, P0w = disc.F[0], disc.Q[0], disc.C[0], disc.P0[0]
    nw = Fw.shape[0]
    n, N = nw + m, len(z)
    ga, Ja, Jaw = h[:, :3], Jx[:, :3], Jw[:, :3]
    f, A, Aw = h[:, 3:], Jx[:, 3:], Jw[:, 3:]
    sO = sigma_x2[O]
    ok = ok & np.isfinite(h).all(-1) & np.isfinite(Jx).all((-1, -2))
    H = np.zeros((N, 3 + m, n))
    H[:, :3, :nw], H[:, :3, nw:], H[:, 3:, nw:] = Jaw @ Cw, Ja[:, :, S], np.eye(m)
    R = np.zeros((N, 3 + m, 3 + m))
    R[:, :3, :3] = accel_sigma**2 * np.eye(3) + (Ja[:, :, O] * sO) @ np.swapaxes(Ja[:, :, O], 1, 2)
    R[:, 3:, 3:] = np.diag(sigma_x2[S])
    ya = z - ga + _bmv(Jaw, w_bar) + _bmv(Ja[:, :, S], x_bar[:, S])
    y = np.concatenate([ya, x_meas[:, S]], 1)
    y = np.where(ok[:, None], y, 0.0)
    # Euler step of s' = f(s, u, w) linearised at (x_bar, w_bar): s+ = (I + dt A) s + dt A_w w + b.
    F = np.zeros((N, n, n))
    F[:, :nw, :nw] = Fw
    F[:, nw:, nw:] = np.eye(m) + dt * A[:, :, S]
    F[:, nw:, :nw] = dt * Aw @ Cw
    b = np.zeros((N, n))
    b[:, nw:] = dt * (f - _bmv(A[:, :, S], x_bar[:, S]) - _bmv(Aw, w_bar))
    q = np.square(np.asarray(jcfg.process_sigma))
    Q = np.zeros((N, n, n))
    Q[:, :nw, :nw] = Qw
    Q[:, nw:, nw:] = dt**2 * (A[:, :, O] * sO) @ np.swapaxes(A[:, :, O], 1, 2) + dt * np.diag(q)
    # The inputs' noise enters the dynamics (e = -dt A_O d) and the accelerometer (v = -J_O d).
    cross = np.zeros((N, n, 3 + m))
    cross[:, nw:, :3] = dt * (A[:, :, O] * sO) @ np.swapaxes(Ja[:, :, O], 1, 2)
    m0 = np.concatenate([np.zeros(nw), x_meas[int(np.argmax(ok)), S]])
    P0 = np.zeros((n, n))
    P0[:nw, :nw] = P0w
    P0[nw:, nw:] = np.diag(sigma_x2[S]) * jcfg.prior_factor**2
    return decorrelate(TimeVarying(F, b, Q, H, R, y, m0, P0, ok), cross), nw


class WindSmoother(AccelKalmanFilter):
    """`smoother`: iterated RTS smoother over the accelerometer-aided filter, then (``joint``)
    the wind smoothed with the body states."""

    name = "smoother"
    smooth = True

    def estimate_one(self, x, u, z, ok, dt):
        """Wind (N,3), covariance (N,3,3) and diagnostics of one flight (numpy inputs)."""
        w, cov, info = super().estimate_one(x, u, z, ok, dt)
        jcfg = self.cfg.joint
        if jcfg is not None and jcfg.passes > 0:
            w, cov, info = self.joint_stage(x, u, z, ok, dt, w, info, jcfg)
        # The model's own error (the networks against the vehicle; a bias the likelihood
        # cannot see, it moves the wind) as independent error per component.
        return w, cov + np.diag(np.square(self.cfg.model_error_std)), info

    def joint_stage(self, x, u, z, ok, dt, w, info, jcfg):
        """Stage 2 from the wind-only stage's wind w and diagnostics info (its wind model)."""
        theta = np.array(list(info["wind_params"].values()))
        disc = discretise(info["wind_model"], theta[None], dt, info["airspeed_mps"], self.cfg.prior)
        x_bar, changes, ut = x.copy(), [], torch.as_tensor(u)
        # Pass 1 is linearised at a lightly averaged state: at the raw measurement, the sensor
        # noise enters the linearisation point (a second-order bias a second pass removes).
        x_bar[:, STATES] = uniform_filter1d(
            x[:, STATES], jcfg.presmooth_samples(dt), 0, mode="nearest"
        )
        for p in range(jcfg.passes):
            lin = linearise_dynamics(
                self.model,
                torch.as_tensor(x_bar),
                ut,
                torch.as_tensor(w),
                self.cfg.chunk,
                self.cfg.kernel,
            )
            tv, nw = joint_model(
                lin, disc, x, z, x_bar, w, ok, dt, self.sigma_x2, self.cfg.accel_sigma, jcfg
            )
            xs, Ps, ll = tv_smoother_compiled(tv)
            w_new = xs[:, :nw] @ disc.C[0].T
            if not np.isfinite(w_new).all():
                raise RotorwindError(f"SMOOTHER: non-finite wind estimate (joint pass {p + 1})")
            changes.append(float(np.abs(w_new - w).max()))
            w, x_bar = w_new, x_bar.copy()
            x_bar[:, STATES] = xs[:, nw:]
            cov = disc.C[0] @ Ps[:, :nw, :nw] @ disc.C[0].T
        return w, cov, {**info, "joint_pass_change_mps": changes, "joint_loglik": ll}
