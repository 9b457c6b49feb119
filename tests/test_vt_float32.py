"""The batched VT's float32 networks (`estimator.batch_network_dtype`, issue 14): the folded
networks in float32 give the float64 values to float32 round-off, the sequential (batched)
solver's wind moves by far less than a tenth of the smallest paper bar (0.004 m/s), and the
single-flight (parallel) solver does not read the setting at all."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from flight_fixtures import conf_yaml, short_flight

from rotorwind.errors import ConfigError
from rotorwind.estimation.base import stack_logs
from rotorwind.estimation.nn_model import Float32Networks, network_model, with_float32_networks
from rotorwind.estimation.vt import VariationalEstimator, VTConfig
from rotorwind.surrogate.coefficient_set import AnalyticCoefficientSet
from rotorwind.surrogate.export import load_coefficient_set
from rotorwind.vehicle.params import default_vehicle


@pytest.fixture(scope="module")
def model():
    params = default_vehicle()
    return network_model(params, load_coefficient_set(None, params))


@pytest.fixture(scope="module")
def logs():
    winds = ([1.0, 1.0, -1.0], [-2.0, 0.5, 0.0], [0.0, -1.5, 0.5])
    return [
        short_flight(0.5, {"mean_mps": w}, noise=True, seed=s) for s, w in enumerate(winds, start=7)
    ]


def _vt(model, **kw):
    cfg = VTConfig.from_config({**conf_yaml("estimator/vt.yaml"), "accel_sigma_mps2": 0.05})
    return VariationalEstimator(model, VTConfig(**{**cfg.__dict__, **kw}))


def test_float32_networks_agree_with_float64(model):
    coefs = model.loads.coefs
    fast = Float32Networks(coefs)
    rng = np.random.default_rng(0)
    alpha = torch.as_tensor(rng.uniform(*coefs.box["alpha"], 500))
    errors = {}
    for group, other in (("rotor", "gamma"), ("shroud", "k")):
        b = torch.as_tensor(rng.uniform(*coefs.box[other], 500))
        ref = getattr(coefs, group)(alpha, b, (0, 1, 2))
        got = getattr(fast, group)(alpha, b, (0, 1, 2))
        assert got.dtype == torch.float64
        errors[group] = float((got - ref).abs().max() / ref.abs().max())
    # measured 3.4e-7 (rotor) / 6.6e-7 (shroud) of the largest coefficient over the training
    # box (float32's eps is 1.2e-7; the networks' own error is < 1 %, verify_surrogates)
    assert 0 < max(errors.values()) < 3e-6, errors


def test_float32_model_keeps_what_it_cannot_fold():
    params = default_vehicle()
    analytic = network_model(params, AnalyticCoefficientSet(params))
    fast = with_float32_networks(analytic)
    x = torch.tensor([[0.1, -0.2]], dtype=torch.float64)
    assert torch.equal(
        fast.loads.coefs.rotor(x[:, 0], x[:, 1]), analytic.loads.coefs.rotor(x[:, 0], x[:, 1])
    )
    assert fast.loads.schedule is analytic.loads.schedule
    assert fast.loads.envelope is analytic.loads.envelope


def test_batched_wind_moves_far_below_the_bars(model, logs):
    b = stack_logs(logs, "state", "accel")
    # the option is the torch path's (the compiled kernel is float64 whatever it says)
    kw = {"solver": "sequential", "kernel": "torch"}
    f64 = _vt(model, batch_network_dtype="float64", **kw).estimate_batch(b)
    f32 = _vt(model, batch_network_dtype="float32", **kw).estimate_batch(b)
    diff = max(float(np.abs(a.wind - c.wind).max()) for a, c in zip(f64, f32, strict=True))
    # measured 1.3e-6 m/s on these 0.5 s flights (the five cases and the envelope flights,
    # full length: <= 1.4e-5, docs/vt_float32_accuracy.json); the smallest bar is 0.04 m/s
    assert 0 < diff < 1e-4
    assert f32[0].config["batch_network_dtype"] == "float32"


def test_single_flight_solver_ignores_the_setting(model, logs):
    b = stack_logs(logs[0], "state", "accel")
    ref = _vt(model, solver="parallel", batch_network_dtype="float64").estimate_batch(b)[0]
    got = _vt(model, solver="parallel", batch_network_dtype="float32").estimate_batch(b)[0]
    np.testing.assert_array_equal(got.wind, ref.wind)


def test_bad_dtype_named():
    cfg = {**conf_yaml("estimator/vt.yaml"), "accel_sigma_mps2": 0.05}
    with pytest.raises(ConfigError, match="estimator.batch_network_dtype"):
        VTConfig.from_config({**cfg, "batch_network_dtype": "float16"})
