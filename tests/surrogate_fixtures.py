"""Shared helpers of the surrogate tests: the real Hydra config with a tiny budget."""

from __future__ import annotations

import functools

import torch
from hydra import compose, initialize_config_dir

from rotorwind.config import to_plain
from rotorwind.paths import CONF_DIR
from rotorwind.surrogate.data import DataSpec, build_data
from rotorwind.surrogate.networks import StackedMLP
from rotorwind.vehicle.params import default_vehicle

TINY_DATA = ["data.n_train=300", "data.n_val=100", "data.n_test=100", "data.grid_points=11"]
TINY_TRAIN = TINY_DATA + [
    "optimizer.phases.adam.epochs=4",
    "optimizer.phases.adam.batch_size=100",
    "optimizer.phases.lbfgs_mse.epochs=4",
    "optimizer.phases.lbfgs_l4.epochs=2",
    "optimizer.phases.lm_l4.epochs=2",
    "optimizer.phases.lbfgs_mse.optimizer.history_size=5",
    "optimizer.phases.lbfgs_l4.optimizer.history_size=5",
    "trainer.check_val_every_n_epoch=2",
    "callbacks.checkpoint.every_n_epochs=2",
    "figure_every_n_epochs=0",
]


def compose_train(overrides=()):
    with initialize_config_dir(str(CONF_DIR), version_base="1.3"):
        return compose("train", overrides=list(overrides))


def tiny_train_cfg(tmp_path, *extra):
    return compose_train(
        TINY_TRAIN + [f"run_dir={tmp_path / 'run'}", f"export_dir={tmp_path / 'export'}", *extra]
    )


@functools.cache
def tiny_data():
    spec = DataSpec.from_config(to_plain(compose_train(TINY_DATA).data))
    return build_data(default_vehicle(), spec)


def random_networks(data, seed=0) -> StackedMLP:
    """Untrained networks with the data's normalisation (export/load tests need no training)."""
    net = StackedMLP(12, (20, 20), generator=torch.Generator().manual_seed(seed))
    net.set_normalization(data.in_lo, data.in_hi, data.out_mean, data.out_std)
    return net
