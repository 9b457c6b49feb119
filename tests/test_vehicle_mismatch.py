"""estimate.py says when a simulated log was flown by another vehicle than the estimator's."""

from __future__ import annotations

import dataclasses
import logging
from types import SimpleNamespace

from rotorwind.tasks.estimate import vehicle_mismatch
from rotorwind.vehicle.params import VehicleParams


def _params(**cfg):
    from hydra import compose, initialize_config_dir

    from rotorwind.config import to_plain
    from rotorwind.paths import CONF_DIR

    with initialize_config_dir(str(CONF_DIR), version_base=None):
        vehicle = to_plain(compose("simulate"))["vehicle"]
    return VehicleParams.from_config({**vehicle, **cfg})


def test_mismatch_is_named_once_and_matching_logs_are_quiet(caplog):
    nominal = _params()
    heavy = dataclasses.replace(nominal, mass=nominal.mass * 1.1)
    assert heavy.digest() != nominal.digest()
    log = SimpleNamespace(meta={"vehicle_digest": heavy.digest()})
    with caplog.at_level(logging.WARNING):
        note = vehicle_mismatch(log, nominal)
    assert heavy.digest() in note and nominal.digest() in note
    assert [r.levelno for r in caplog.records] == [logging.WARNING]
    assert (
        vehicle_mismatch(SimpleNamespace(meta={"vehicle_digest": nominal.digest()}), nominal)
        is None
    )
    assert vehicle_mismatch(SimpleNamespace(meta={}), nominal) is None  # a real log: no digest
