"""The network-based vehicle model f_NN(x, u, w_e) and g_NN (Eqs. 8, 9, 11, 12).

Same 6-DOF code as the simulator (`vehicle.dynamics.VehicleModel`); only the load model
differs: coefficients come from a `CoefficientSet` (the exported networks by default) plus the
rotor's rate and control derivatives and trim correction, scheduled on each sample's airspeed
and angle of attack (`surrogate.schedule`), instead of the analytic blade-element and shroud
models.  Torch only (batched over any leading shape, float64, differentiable in w_e).
"""

from __future__ import annotations

import copy
import warnings

import torch

from ..surrogate.schedule import operating_schedule
from ..vehicle.aero import flow, to_body, velocity_parameter
from ..vehicle.coefficients import rotor_scales
from ..vehicle.dynamics import VehicleModel
from ..vehicle.params import VehicleParams
from ..vehicle.rotor import solve_inflow


class EnvelopeCounter:
    """Counts network evaluations outside the training box; warns once per run."""

    def __init__(self, box: dict):
        self.box = box
        self.reset()

    def reset(self):
        self.outside = {"alpha": 0, "k": 0, "gamma": 0}
        self.total = 0
        self._warned = False

    def update(self, alpha, k, gamma):
        self.total += alpha.numel()
        for name, v in (("alpha", alpha), ("k", k), ("gamma", gamma)):
            lo, hi = self.box[name]
            self.outside[name] += int(((v < lo) | (v > hi)).sum())

    def warn_if_needed(self, context: str = "estimation"):
        n = sum(self.outside.values())
        if n and not self._warned:
            self._warned = True
            warnings.warn(
                f"{context}: {n} network evaluations outside the training box "
                f"(alpha {self.outside['alpha']}, k {self.outside['k']}, gamma "
                f"{self.outside['gamma']} of {self.total}); estimates there are extrapolated",
                RuntimeWarning,
                stacklevel=2,
            )


FORCE_OUTPUTS = (0, 1, 2)  # C_x, C_y, C_z of either group: all the specific force reads


class NetworkLoads:
    """Loads from zero-rate network coefficients plus the rotor's trim correction, rate and
    control derivatives scheduled on each sample's airspeed and angle of attack
    (`surrogate.schedule`)."""

    force_only = True  # takes moments=False (VehicleModel.specific_force)

    def __init__(self, params: VehicleParams, coefs, track_envelope: bool = True, schedule=None):
        self.params, self.coefs = params, coefs
        self.fs, self.ms = rotor_scales(params)
        self.envelope = EnvelopeCounter(coefs.box) if track_envelope else None
        if schedule is None:  # the trim schedule of this vehicle for this coefficient set
            schedule = operating_schedule(params, coefs)
        self.schedule = schedule
        self.shr_rate = coefs.shroud_rate_derivatives.T.contiguous()

    def _rotor(self, f, gamma, rates, ctrl, rows, want):
        """The six rotor coefficients in body axes (only `rows` right when want is set)."""
        x = torch.cat([rates / self.params.rotor.omega, ctrl], -1)
        a, fixed = self.schedule.terms(f.V, f.alpha, x, rows, (f.cos_b, f.sin_b))
        nn = self.coefs.rotor(f.alpha, gamma, want)
        # At the trim of the sample's (V, alpha) the rotor is NN + Delta at its controls u*:
        # `a` takes that trim's cyclic loads out before the rotation by beta_h, `fixed` puts
        # them back with the rate and control deviations' loads, linearised in the wind frame
        # and turned to body axes by the schedule (conf/schedule/level.yaml `sideslip`).
        if len(rows) == 6:
            flow_part = (nn + a).unbind(-1)
        else:  # forces only: the moments are neither read nor rotated into the forces
            zero = torch.zeros_like(a[..., 0])
            flow_part = (*(nn[..., :3] + a).unbind(-1), zero, zero, zero)
        return torch.stack(to_body(*flow_part, f)[: len(rows)], -1) + fixed

    def __call__(self, ur, vr, wr, p, q, r, dA, dB, dC, dP, moments: bool = True):
        """Body loads (X, Y, Z, L, M, N) and aux.  moments=False: only the forces are right
        (the accelerometer model): the moment networks are not evaluated."""
        P, rp = self.params, self.params.rotor
        want = None if moments else FORCE_OUTPUTS
        f = flow(ur, vr, wr)
        vt = rp.tip_speed
        gamma = f.V / vt
        rates = torch.stack(torch.broadcast_tensors(p, q, r), -1)
        ctrl = torch.stack(torch.broadcast_tensors(dA, dB, dC, dP), -1)
        rot = self._rotor(f, gamma, rates, ctrl, tuple(range(6)) if moments else want, want)
        if not moments:
            zero = torch.zeros_like(rot[..., :3])
            rot = torch.cat([rot, zero], -1)
        cx, cy, cz, cl, cm, cn = rot.unbind(-1)
        mu2 = (ur * ur + vr * vr) / (vt * vt)
        li = solve_inflow(cz, 0.0, mu2, wr / vt, rp.vrs_min_inflow, rp.newton_iterations)
        v_R = li * vt
        k, vf = velocity_parameter(f.V, wr, v_R)
        if self.envelope is not None:
            with torch.no_grad():
                self.envelope.update(f.alpha, k, gamma)
        shr = torch.stack(to_body(*self.coefs.shroud(f.alpha, k, want).unbind(-1), f), -1)
        shr = shr + (rates * (P.diameter / 2 / vf).unsqueeze(-1)) @ self.shr_rate
        qs = 0.5 * P.rho * vf * vf * P.area
        sx, sy, sz, sl, sm, sn = shr.unbind(-1)
        qsd = qs * P.diameter
        loads = (
            -self.fs * cx + qs * sx,
            -self.fs * cy + qs * sy,
            -self.fs * cz + qs * sz,
            self.ms * cl + qsd * sl,
            self.ms * cm + qsd * sm,
            self.ms * cn + qsd * sn,
        )
        return loads, {"v_R": v_R, "k": k, "alpha": f.alpha, "gamma": gamma, "V": f.V, "Vf": vf}


def network_model(params: VehicleParams, coefs) -> VehicleModel:
    """f_NN and g_NN: the shared 6-DOF equations with network loads."""
    return VehicleModel(params, NetworkLoads(params, coefs))


def wind_jacobian(model: VehicleModel, x, u, w, create_graph: bool = False):
    """g = specific force at (x, u, w) and J = dg/dw (..., 3, 3), from 3 batched reverse passes
    (each sample's output depends only on its own wind, so summing over samples is exact)."""
    with torch.enable_grad():
        w = w.detach().requires_grad_(True)
        g = model.specific_force(x, u, w)
        rows = [
            torch.autograd.grad(g[..., i].sum(), w, retain_graph=True, create_graph=create_graph)[0]
            for i in range(3)
        ]
    return g, torch.stack(rows, -2)


class Float32Networks:
    """A network coefficient set's folded networks (`NetworkCoefficientSet._fused`) evaluated
    in float32, inputs and outputs float64: the networks' tanh and products are the
    arithmetic-bound part of a large model call; the physics around them (flow angles,
    inflow Newton with its 1e-13 check, schedule) stays float64.  Every other attribute is
    the wrapped set's.  A set without folded networks (analytic, other depths) is
    evaluated as it is."""

    def __init__(self, coefs):
        self._coefs, self._cache = coefs, {}

    def __getattr__(self, name):
        if name.startswith("__") or name in ("_coefs", "_cache"):  # copy/pickle: no recursion
            raise AttributeError(name)
        return getattr(self._coefs, name)

    def _params(self, group, outputs):
        key = (group, outputs)
        if key not in self._cache:
            fused = getattr(self._coefs, "_fused", lambda *_: None)(group, outputs)
            self._cache[key] = (
                None
                if fused is None or fused[4].dim() != 2
                else [t.float() if isinstance(t, torch.Tensor) else t for t in fused]
            )
        return self._cache[key]

    def _evaluate(self, group, a, b, outputs):
        params = self._params(group, outputs)
        if params is None:
            return getattr(self._coefs, group)(a, b, outputs)
        _, _, w0, b0, w1, b1, w2, c = params
        a, b = torch.broadcast_tensors(torch.as_tensor(a), torch.as_tensor(b))
        x = torch.stack((a.reshape(-1), b.reshape(-1)), -1).float()  # (M, 2)
        h = torch.tanh(torch.addmm(b1, torch.tanh(torch.addmm(b0, x, w0)), w1))
        return torch.addmm(c, h, w2).double().reshape(*a.shape, 6)

    def shroud(self, alpha, k, outputs=None):
        return self._evaluate("shroud", alpha, k, outputs)

    def rotor(self, alpha, gamma, outputs=None):
        return self._evaluate("rotor", alpha, gamma, outputs)


def with_float32_networks(model: VehicleModel) -> VehicleModel:
    """The same vehicle model with its networks evaluated in float32 (`Float32Networks`);
    schedule and out-of-box counter shared with `model`.  A model without network loads is
    returned as it is."""
    loads = model.loads
    if not isinstance(loads, NetworkLoads):
        return model
    fast = copy.copy(loads)  # same schedule, counter and derivatives
    fast.coefs = Float32Networks(loads.coefs)
    return VehicleModel(model.params, fast)
