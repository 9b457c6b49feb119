"""Lightning wrappers: the data module (analytic samples) and the stacked-network module.

Training is full batch on the 40,000 pairs per box, in phases run one after the other, each with
its own optimiser (manual optimisation):

- minibatch phases (`batch_size` set, e.g. Adam): one epoch = one pass over the training set in
  shuffled minibatches (the shuffle is seeded by (seed, epoch), so a resumed run repeats it);
- full-batch phases (`batch_size: null`, e.g. `BatchedLBFGS`): one epoch = one optimiser
  iteration on the whole training set.

The loss of network i is mean |z_i - z_i*|^p over its training points, in standardised target
units; p = 2 is the MSE, a larger p weights the worst points more (the target is a max error).
Only networks that are not zero by symmetry are trained; the others keep out_std = 0.

At each validation the module keeps, per network, the parameters with the lowest validation max
error seen so far (`best_theta`); those are what gets exported.  `val/best_max_err_pct` (the
worst network's best) is what early stopping and checkpointing monitor.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import lightning as L
import torch
from torch.utils.data import DataLoader, Dataset

from ..vehicle.params import VehicleParams
from . import figures
from .data import (
    GROUP_INPUTS,
    GROUP_NAMES,
    GROUP_SLICE,
    GROUPS,
    DataSpec,
    SurrogateData,
    build_data,
    slice_inputs,
)
from .networks import StackedMLP, stacked_forward

JACOBIAN_CHUNK = 8192  # points per Jacobian block in Levenberg-Marquardt (8 x 8192 x 501 doubles)


@dataclass(frozen=True)
class Phase:
    """One training phase: `epochs` epochs with one optimiser and one loss exponent."""

    name: str
    epochs: int
    loss_power: float
    batch_size: int | None  # None: full batch
    make_optimizer: Callable  # params -> torch.optim.Optimizer
    make_scheduler: Callable | None = None  # optimizer -> LR scheduler, stepped once per epoch

    def describe(self) -> dict:
        return {
            "name": self.name,
            "epochs": self.epochs,
            "loss_power": self.loss_power,
            "batch_size": self.batch_size,
        }


class _Single(Dataset):
    """A dataset of one item: the whole split (full-batch training)."""

    def __init__(self, item):
        self.item = item

    def __len__(self):
        return 1

    def __getitem__(self, i):
        return self.item


class SurrogateDataModule(L.LightningDataModule):
    """Builds the data once (deterministic in the seed) and serves whole splits."""

    def __init__(self, params: VehicleParams, spec: DataSpec):
        super().__init__()
        self.params = params
        self.spec = spec
        self.data: SurrogateData | None = None
        self._batches = {}

    def setup(self, stage: str | None = None) -> None:
        if self.data is not None:
            return
        self.data = build_data(self.params, self.spec)
        d = self.data
        for split in ("train", "val"):
            xn, z = d.normalized(split)
            y = d.splits[split].y[d.active]
            pct = 100.0 * d.out_std[d.active] / y.abs().amax(1)  # raw error -> % of max |y|
            self._batches[split] = (xn, z, pct)

    def train_dataloader(self):
        return DataLoader(_Single(self._batches["train"]), batch_size=None)

    def val_dataloader(self):
        return DataLoader(_Single(self._batches["val"]), batch_size=None)


def group_forward(net: StackedMLP, group: str, x: torch.Tensor) -> torch.Tensor:
    """The six networks of `group` on physical inputs x (n, 2) -> (n, 6)."""
    s = GROUP_SLICE[group]
    xs = x.unsqueeze(0).expand(6, -1, -1)
    out = stacked_forward(
        xs,
        [w[s] for w in net.weights],
        [b[s] for b in net.biases],
        net.in_lo[s],
        net.in_hi[s],
        net.out_mean[s],
        net.out_std[s],
    )
    return out.T


class SurrogateModule(L.LightningModule):
    """Twelve stacked 2-20-20-1 tanh networks trained in phases (see module docstring)."""

    def __init__(
        self,
        names,
        active,
        hidden=(20, 20),
        phases=(),
        seed: int = 0,
        chunk_size: int = 10000,
        figure_every_n_epochs: int = 0,
    ):
        super().__init__()
        self.automatic_optimization = False
        self.names = tuple(names)
        self.phases = tuple(p for p in phases if p.epochs > 0)
        self.seed = int(seed)
        self.chunk_size = int(chunk_size)
        self.figure_every_n_epochs = int(figure_every_n_epochs)
        self.save_hyperparameters(
            {
                "names": list(self.names),
                "active": [int(i) for i in active],
                "hidden": [int(h) for h in hidden],
                "seed": self.seed,
                "chunk_size": self.chunk_size,
                "phases": [p.describe() for p in self.phases],
            },
            logger=False,
        )
        gen = torch.Generator().manual_seed(self.seed)
        self.net = StackedMLP(len(self.names), hidden, generator=gen)
        self.register_buffer("active_idx", torch.as_tensor(list(active), dtype=torch.long))
        self.register_buffer(
            "best_err", torch.full((len(self.names),), math.inf, dtype=torch.float64)
        )
        self.register_buffer("best_theta", self.net.flat_parameters().clone())
        ends, e = [], 0
        for p in self.phases:
            e += p.epochs
            ends.append(e)
        self.phase_ends = ends
        self.evals = {p.name: 0 for p in self.phases}  # loss evaluations per phase (this process)
        self.steps = {p.name: 0 for p in self.phases}  # optimiser steps per phase (this process)

    @property
    def total_epochs(self) -> int:
        return self.phase_ends[-1] if self.phase_ends else 0

    def phase_at(self, epoch: int) -> int:
        for i, end in enumerate(self.phase_ends):
            if epoch < end:
                return i
        return len(self.phases) - 1

    # -- optimisers -------------------------------------------------------------------------
    def configure_optimizers(self):
        opts, scheds = [], []
        self._sched_of = {}
        for i, p in enumerate(self.phases):
            opt = p.make_optimizer(self.net.parameters())
            opts.append(opt)
            if p.make_scheduler is not None:
                self._sched_of[i] = len(scheds)
                scheds.append(p.make_scheduler(opt))
        return (opts, scheds) if scheds else opts

    def _optimizer(self, i):
        opts = self.optimizers()
        return opts[i] if isinstance(opts, list) else opts

    def _scheduler(self, i):
        if i not in self._sched_of:
            return None
        s = self.lr_schedulers()
        return s[self._sched_of[i]] if isinstance(s, list) else s

    # -- loss -------------------------------------------------------------------------------
    @staticmethod
    def _power(d, p):
        if p == 2:
            return d * d
        if p == 4:
            d2 = d * d
            return d2 * d2
        return d.abs().pow(p)

    def training_step(self, batch, batch_idx):
        xn, z, pct = batch
        idx = self.active_idx
        i = self.phase_at(self.current_epoch)
        ph = self.phases[i]
        opt = self._optimizer(i)
        n = z.shape[1]
        full = len(self.names)
        if ph.batch_size is None and not getattr(opt.optimizer, "uses_gradients", True):
            opt.step(
                closure=lambda: self._losses(xn, z, ph.loss_power, full),
                normal_equations=lambda: self._normal_equations(xn, z, ph.loss_power, full),
            )
            self.evals[ph.name] = opt.optimizer.n_evals
            self.steps[ph.name] += 1
        elif ph.batch_size is None:
            chunks = list(
                zip(xn.split(self.chunk_size, 1), z.split(self.chunk_size, 1), strict=True)
            )

            def closure():
                total = xn.new_zeros(idx.numel())
                for xc, zc in chunks:
                    part = self._power(self.net.raw(xc, idx) - zc, ph.loss_power).sum(1) / n
                    self.manual_backward(part.sum())
                    total = total + part.detach()
                self.evals[ph.name] += 1
                return xn.new_zeros(full).index_copy(0, idx, total)

            opt.step(closure=closure)
            self.steps[ph.name] += 1
        else:
            gen = torch.Generator().manual_seed(self.seed * 7919 + self.current_epoch)
            perm = torch.randperm(n, generator=gen)
            for sel in perm.split(ph.batch_size):
                opt.zero_grad()
                d = self.net.raw(xn[:, sel], idx) - z[:, sel]
                self.manual_backward(self._power(d, ph.loss_power).mean(1).sum())
                opt.step()
                self.evals[ph.name] += 1
                self.steps[ph.name] += 1
            sched = self._scheduler(i)
            if sched is not None:
                sched.step()
        if self._is_val_epoch():
            with torch.no_grad():
                d = self.net.raw(xn, idx) - z
                self._log_metrics("train", (d * d).mean(1), d.abs().amax(1) * pct)
                self.log("train/phase", float(i), on_step=False, on_epoch=True)
                self.log(
                    "train/lr",
                    float(opt.param_groups[0].get("lr", 0.0)),
                    on_step=False,
                    on_epoch=True,
                )

    @torch.no_grad()
    def _losses(self, xn, z, p, full):
        """Per-network losses mean |e|^p (all networks; 0 for the untrained ones)."""
        idx = self.active_idx
        total = xn.new_zeros(idx.numel())
        for xc, zc in zip(xn.split(self.chunk_size, 1), z.split(self.chunk_size, 1), strict=True):
            total += self._power(self.net.raw(xc, idx) - zc, p).sum(1)
        return xn.new_zeros(full).index_copy(0, idx, total / z.shape[1])

    @torch.no_grad()
    def _normal_equations(self, xn, z, p, full):
        """Gauss-Newton (IRLS) normal equations of mean |e|^p for BatchedLevenbergMarquardt,
        for all networks (identity / zero rows for the untrained ones), and the losses."""
        idx = self.active_idx
        A, b, loss = self.net.gauss_newton(xn, z, p, idx, min(self.chunk_size, JACOBIAN_CHUNK))
        P = A.shape[-1]
        A_full = torch.eye(P, dtype=A.dtype).expand(full, P, P).clone()
        A_full[idx] = A
        return (
            A_full,
            xn.new_zeros(full, P).index_copy(0, idx, b),
            xn.new_zeros(full).index_copy(0, idx, loss),
        )

    def _is_val_epoch(self) -> bool:
        every = getattr(self.trainer, "check_val_every_n_epoch", 1) or 1
        return (self.current_epoch + 1) % every == 0

    def _log_metrics(self, prefix, mse, err_pct):
        out = {}
        for j, k in enumerate(self.active_idx.tolist()):
            out[f"{prefix}/loss/{self.names[k]}"] = mse[j]
            out[f"{prefix}/max_err_pct/{self.names[k]}"] = err_pct[j]
        out[f"{prefix}/max_err_pct"] = err_pct.max()
        self.log_dict(out, on_step=False, on_epoch=True)

    def validation_step(self, batch, batch_idx):
        xn, z, pct = batch
        idx = self.active_idx
        d = self.net.raw(xn, idx) - z
        err = d.abs().amax(1) * pct
        self._log_metrics("val", (d * d).mean(1), err)
        if not self.trainer.sanity_checking:
            better = err < self.best_err[idx]
            if bool(better.any()):
                k = idx[better]
                self.best_err[k] = err[better]
                self.best_theta[k] = self.net.flat_parameters()[k]
        best = self.best_err[idx]
        self.log(
            "val/best_max_err_pct",
            best.max() if bool(torch.isfinite(best).all()) else err.max(),
            on_step=False,
            on_epoch=True,
        )

    def on_validation_epoch_end(self):
        e = self.current_epoch + 1
        if (
            self.figure_every_n_epochs > 0
            and e % self.figure_every_n_epochs == 0
            and not self.trainer.sanity_checking
        ):
            log_figures(self.logger, self.trainer.datamodule.data, self.net, step=e)

    # -- results ----------------------------------------------------------------------------
    def best_network(self) -> StackedMLP:
        """A copy of the networks with each one's best validation parameters."""
        net = StackedMLP(len(self.names), self.net.hidden)
        net.load_state_dict(self.net.state_dict())
        theta = self.best_theta.clone()
        never = ~torch.isfinite(self.best_err)  # never validated: current parameters
        theta[never] = self.net.flat_parameters()[never]
        net.load_flat_parameters(theta)
        return net


def log_figures(logger, data: SurrogateData, net: StackedMLP, step: int, n_alpha: int = 181):
    """Slices and error maps of both groups to a TensorBoard logger (no-op for others)."""
    exp = getattr(logger, "experiment", None)
    if exp is None or not hasattr(exp, "add_figure"):
        return
    grid = data.splits["grid"]
    n = data.spec.grid_points
    with torch.no_grad():
        for g in GROUPS:
            s = GROUP_SLICE[g]
            second = GROUP_INPUTS[g][1]
            box = data.spec.group_box(g)
            alpha, seconds = slice_inputs(box, n_alpha)
            fig = figures.slice_figure(
                g,
                GROUP_NAMES[g],
                second,
                alpha,
                seconds,
                lambda x, g=g: data.analytic(g, x),
                lambda x, g=g: group_forward(net, g, x),
            )
            exp.add_figure(f"figures/{g}_slices", fig, global_step=step, close=True)
            xg = grid.x[s.start]
            yn = group_forward(net, g, xg).T
            ya = grid.y[s]
            scale = ya.abs().amax(1, keepdim=True)
            err = (yn - ya).abs() / torch.where(scale > 0, scale, 1.0) * 100.0
            fig = figures.error_map_figure(g, GROUP_NAMES[g], second, xg, err, n)
            exp.add_figure(f"figures/{g}_error_map", fig, global_step=step, close=True)
