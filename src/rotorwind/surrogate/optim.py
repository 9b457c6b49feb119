"""L-BFGS run independently for every network of a stacked module.

`torch.optim.LBFGS` treats all parameters as one vector: with twelve stacked networks their
curvature pairs, step lengths and line searches would be shared, so each network would be trained
worse than on its own (measured: 2-3x larger max errors after the same number of iterations).
`BatchedLBFGS` keeps one history, one initial-Hessian scale and one backtracking line search per
index of the leading dimension that every parameter shares: the networks are optimised exactly as
if each ran its own L-BFGS, in one batched pass per function evaluation.

The closure must return the per-network losses, shape (n_nets,), after filling `.grad` with the
gradient of their sum (network i's parameters only see loss i, so that is each network's own
gradient).
"""

from __future__ import annotations

import torch
from torch.optim import Optimizer


class BatchedLBFGS(Optimizer):
    """Per-network L-BFGS with a backtracking (Armijo) line search.

    history_size: curvature pairs kept per network.  c1: Armijo sufficient-decrease constant.
    max_backtracks: line-search trials per step; a network whose trials all fail keeps its
    parameters and restarts from steepest descent (it has converged to round-off).
    """

    def __init__(self, params, history_size: int = 50, c1: float = 1e-4, max_backtracks: int = 12):
        if history_size < 1:
            raise ValueError(f"history_size must be >= 1, got {history_size}")
        if not 0.0 < c1 < 0.5:
            raise ValueError(f"c1 must be in (0, 0.5), got {c1}")
        super().__init__(
            params, dict(history_size=history_size, c1=c1, max_backtracks=max_backtracks)
        )
        if len(self.param_groups) != 1:
            raise ValueError("BatchedLBFGS takes one parameter group")
        self._params = self.param_groups[0]["params"]
        n = {p.shape[0] for p in self._params}
        if len(n) != 1:
            raise ValueError(f"all parameters must share the leading (network) dimension, got {n}")
        self.n_nets = n.pop()

    # flat (n_nets, P) views of the parameters and their gradients
    def _flat(self) -> torch.Tensor:
        return torch.cat([p.detach().reshape(self.n_nets, -1) for p in self._params], 1)

    def _flat_grad(self) -> torch.Tensor:
        return torch.cat(
            [
                (p.grad if p.grad is not None else torch.zeros_like(p)).reshape(self.n_nets, -1)
                for p in self._params
            ],
            1,
        )

    def _assign(self, theta: torch.Tensor) -> None:
        i = 0
        with torch.no_grad():
            for p in self._params:
                n = p[0].numel()
                p.copy_(theta[:, i : i + n].reshape(p.shape))
                i += n

    def _evaluate(self, closure, theta):
        self._assign(theta)
        with torch.enable_grad():
            for p in self._params:
                p.grad = None
            f = closure()
        return f.detach().reshape(self.n_nets).clone(), self._flat_grad().clone()

    def _state(self, theta):
        st = self.state[self._params[0]]
        if "S" not in st:
            n, P = theta.shape
            m = self.param_groups[0]["history_size"]
            st["S"] = theta.new_zeros(n, m, P)
            st["Y"] = theta.new_zeros(n, m, P)
            st["rho"] = theta.new_zeros(n, m)  # 0 marks an empty (or discarded) slot
            st["k"] = 0
            st["n_evals"] = 0
        return st

    def _direction(self, st, g):
        """-H g by the two-loop recursion, per network."""
        S, Y, rho = st["S"], st["Y"], st["rho"]
        m = S.shape[1]
        order = [(st["k"] - 1 - i) % m for i in range(m)]  # newest first
        q = g.clone()
        a = g.new_zeros(g.shape[0], m)
        for j in order:
            a[:, j] = rho[:, j] * (S[:, j] * q).sum(-1)
            q -= a[:, j, None] * Y[:, j]
        newest = order[0]
        ys = (S[:, newest] * Y[:, newest]).sum(-1)
        yy = (Y[:, newest] * Y[:, newest]).sum(-1)
        first = torch.clamp(1.0 / g.abs().sum(-1).clamp_min(1e-300), max=1.0)
        scale = torch.where(rho[:, newest] > 0, ys / yy.clamp_min(1e-300), first)
        r = scale[:, None] * q
        for j in reversed(order):
            b = rho[:, j] * (Y[:, j] * r).sum(-1)
            r += (a[:, j] - b)[:, None] * S[:, j]
        return -r

    @torch.no_grad()
    def step(self, closure):
        """One L-BFGS iteration per network; returns the per-network losses after the step."""
        group = self.param_groups[0]
        c1, max_bt = group["c1"], group["max_backtracks"]
        theta = self._flat()
        st = self._state(theta)
        if "f" not in st:
            st["f"], st["g"] = self._evaluate(closure, theta)
            st["n_evals"] += 1
        f, g = st["f"], st["g"]

        d = self._direction(st, g)
        gd = (g * d).sum(-1)
        uphill = gd > 0  # a stale history can give an ascent direction: restart those networks
        if bool(uphill.any()):
            st["rho"][uphill] = 0.0
            d[uphill] = -g[uphill] * torch.clamp(
                1.0 / g[uphill].abs().sum(-1, keepdim=True), max=1.0
            )
            gd = (g * d).sum(-1)

        t = torch.ones_like(f)
        done = torch.zeros_like(f, dtype=torch.bool)
        f_new, g_new, theta_new = f.clone(), g.clone(), theta.clone()
        for _ in range(max_bt):
            cand = torch.where(done[:, None], theta_new, theta + t[:, None] * d)
            fc, gc = self._evaluate(closure, cand)
            st["n_evals"] += 1
            ok = ~done & torch.isfinite(fc) & (fc <= f + c1 * t * gd)
            f_new = torch.where(ok, fc, f_new)
            g_new = torch.where(ok[:, None], gc, g_new)
            theta_new = torch.where(ok[:, None], cand, theta_new)
            done |= ok
            if bool(done.all()):
                break
            # quadratic interpolation of the failed trial, safeguarded to [0.1 t, 0.5 t]
            denom = 2 * (fc - f - gd * t)
            t_q = torch.where(torch.isfinite(fc) & (denom > 0), -gd * t * t / denom, 0.1 * t)
            t = torch.where(done, t, torch.minimum(torch.maximum(t_q, 0.1 * t), 0.5 * t))

        # networks whose line search failed keep their parameters and forget their history
        st["rho"][~done] = 0.0
        s = theta_new - theta
        y = g_new - g
        sy = (s * y).sum(-1)
        keep = done & (sy > 1e-10 * s.norm(dim=-1) * y.norm(dim=-1)) & (sy > 0)
        j = st["k"] % st["S"].shape[1]
        st["S"][:, j] = torch.where(keep[:, None], s, 0.0)
        st["Y"][:, j] = torch.where(keep[:, None], y, 0.0)
        st["rho"][:, j] = torch.where(keep, 1.0 / torch.where(keep, sy, 1.0), 0.0)
        st["k"] += 1
        # the parameters must end at theta_new (the last trial may have been elsewhere)
        self._assign(theta_new)
        st["f"], st["g"] = f_new, g_new
        return f_new


class BatchedLevenbergMarquardt(Optimizer):
    """Levenberg-Marquardt per network for losses mean |e|^p (Gauss-Newton / IRLS).

    `step(closure, normal_equations)`: normal_equations() returns (A (n_nets, P, P),
    b (n_nets, P)[, losses (n_nets,)]) at the current parameters, with A = (p - 1) sum w J^T J
    and b = sum w e J, w = |e|^(p-2) (the Gauss-Newton model of the loss up to a common factor);
    closure() returns the per-network losses (no gradients needed).  Each network solves
    (A + lambda mean(diag A) I) delta = -b, keeps the step if its loss drops (lambda /=
    decrease) and otherwise retries with lambda *= increase, independently of the others.

    The full-batch Gauss-Newton matrix of a 501-parameter network costs ~20x an L-BFGS
    iteration but converges much further: it is the polishing phase.  (Building A from a subset
    of the points, even each network's largest-|e| quarter, was tried: it stalls.)
    """

    uses_gradients = False

    def __init__(
        self,
        params,
        damping: float = 1e-3,
        increase: float = 5.0,
        decrease: float = 3.0,
        max_tries: int = 8,
    ):
        if damping <= 0 or increase <= 1 or decrease <= 1 or max_tries < 1:
            raise ValueError("need damping > 0, increase > 1, decrease > 1, max_tries >= 1")
        super().__init__(
            params,
            dict(
                damping=damping,
                increase=increase,
                decrease=decrease,
                max_tries=max_tries,
            ),
        )
        self._params = self.param_groups[0]["params"]
        n = {p.shape[0] for p in self._params}
        if len(n) != 1:
            raise ValueError(f"all parameters must share the leading (network) dimension, got {n}")
        self.n_nets = n.pop()

    _flat = BatchedLBFGS._flat
    _assign = BatchedLBFGS._assign

    @property
    def n_evals(self) -> int:
        return int(self.state[self._params[0]].get("n_evals", 0))

    @torch.no_grad()
    def step(self, closure, normal_equations=None):
        if normal_equations is None:
            raise ValueError("BatchedLevenbergMarquardt.step needs normal_equations")
        group = self.param_groups[0]
        theta = self._flat()
        st = self.state[self._params[0]]
        if "lambda" not in st:
            st["lambda"] = theta.new_full((self.n_nets,), group["damping"])
            st["n_evals"] = 0
        lam = st["lambda"]
        self._assign(theta)
        neq = normal_equations()
        A, b = neq[0], neq[1]
        if len(neq) > 2:  # the losses at the current point came with the normal equations
            f = neq[2].detach().reshape(self.n_nets).clone()
        else:
            f = closure().detach().reshape(self.n_nets).clone()
            st["n_evals"] += 1
        eye = torch.eye(A.shape[-1], dtype=A.dtype, device=A.device)
        scale = A.diagonal(0, 1, 2).mean(-1).clamp_min(1e-300)[:, None, None]
        done = torch.zeros_like(f, dtype=torch.bool)
        theta_new, f_new = theta.clone(), f.clone()
        for _ in range(group["max_tries"]):
            L, info = torch.linalg.cholesky_ex(A + lam[:, None, None] * scale * eye)
            delta = torch.cholesky_solve(-b.unsqueeze(-1), L).squeeze(-1)
            ok_solve = (info == 0) & torch.isfinite(delta).all(-1)
            cand = torch.where(done[:, None] | ~ok_solve[:, None], theta_new, theta + delta)
            self._assign(cand)
            fc = closure().detach().reshape(self.n_nets)
            st["n_evals"] += 1
            ok = ~done & ok_solve & torch.isfinite(fc) & (fc < f)
            theta_new = torch.where(ok[:, None], cand, theta_new)
            f_new = torch.where(ok, fc, f_new)
            lam = torch.where(
                ok, lam / group["decrease"], torch.where(done, lam, lam * group["increase"])
            )
            done |= ok | (
                b.abs().amax(-1) == 0
            )  # zero gradient (untrained networks): nothing to do
            if bool(done.all()):
                break
        st["lambda"] = lam.clamp(1e-12, 1e8)
        self._assign(theta_new)
        return f_new
