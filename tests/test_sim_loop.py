"""Issue 14: the single-flight simulator's compiled loop (flight/sim_loop.py) is the Python
loop of `simulate.simulate`, operation for operation: the same flight bit for bit through gain
redesigns, a flight plan's moving reference and altitude shear; the same envelope errors; the
progress callback still called."""

from __future__ import annotations

import copy

import numpy as np
import pytest

from rotorwind.errors import EnvelopeError
from rotorwind.flight import run as flight_run
from rotorwind.flight import simulate as sim_module
from rotorwind.flight.lqr import StabilityAugmentation
from rotorwind.flight.run import Setup
from rotorwind.flight.step_study import _cfg
from rotorwind.jit import numba

pytestmark = pytest.mark.skipif(numba is None, reason="the compiled loop needs numba")


class _PythonLoop(StabilityAugmentation):
    """The same controller under another type: `simulate` takes its Python loop."""


def _inputs(over):
    setup = Setup.from_config(_cfg("simulate", over))
    return setup, flight_run.prepare(setup)


def _fly(setup, inp, python: bool, progress=None):
    sas = copy.deepcopy(inp.sas)
    if python:
        sas.__class__ = _PythonLoop
    res = sim_module.simulate(
        inp.model,
        sas,
        inp.wind_half,
        inp.trim.state,
        inp.n_steps,
        setup.sim,
        progress=progress,
        wind_left=inp.wind_left,
        shear=inp.shear,
    )
    return res, sas


def _same(a, b):
    for name in ("t", "state", "state_dot", "controls", "wind", "accel"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)
    for name in a.aux:
        np.testing.assert_array_equal(a.aux[name], b.aux[name], err_msg=name)
    assert a.refreshes == b.refreshes


@pytest.mark.parametrize(
    "over",
    [
        # turbulence and a step gust; a 2 % drift threshold makes the LQR redesign often
        ["case=case1", "case.duration_s=6", "controller.reschedule_threshold=0.02"],
        ["case=turn", "case.duration_s=8"],  # a plan: moving reference, redesigns
        ["case=climb_shear", "case.duration_s=6"],  # a plan through a power-law shear
    ],
    ids=["redesigns", "plan", "shear"],
)
def test_compiled_loop_is_the_python_loop(over):
    setup, inp = _inputs(over)
    assert sim_module._compiles(inp.model, inp.sas, inp.shear)
    calls = []
    compiled, sas_c = _fly(setup, inp, python=False, progress=calls.append)
    python, sas_p = _fly(setup, inp, python=True)
    _same(compiled, python)
    assert compiled.refreshes > 0 or over[0] == "case=climb_shear"
    np.testing.assert_array_equal(sas_c.gain, sas_p.gain)  # the controller left as the loop's
    np.testing.assert_array_equal(sas_c.x_ref, sas_p.x_ref)
    assert calls[-1] == inp.n_steps and calls == sorted(calls)


def test_linear_shear_is_the_python_loops():
    """The gradient form of the shear (the other branch of `sim_loop._wind`)."""
    shear = (
        "+case.wind.shear={ref_altitude_m: 90.0, ref_mps: [2.0, -1.0, 0.5], "
        "gradient_per_s: [0.05, 0.02, -0.01]}"
    )
    setup, inp = _inputs(["case=case3", "case.duration_s=3", shear])
    assert inp.shear is not None and inp.shear.__self__.gradient is not None
    compiled, _ = _fly(setup, inp, python=False)
    python, _ = _fly(setup, inp, python=True)
    assert np.abs(compiled.wind - python.wind).max() == 0.0
    _same(compiled, python)


def test_envelope_errors_are_the_python_loops():
    """A flight whose airspeed leaves the range (case 3 slows from 28.75 to 28.70 m/s) stops at
    the same step with the same message."""
    setup, inp = _inputs(
        ["case=case3", "case.duration_s=4", "sim.airspeed_range_mps=[28.72, 45.0]"]
    )
    messages = []
    for python in (False, True):
        with pytest.raises(EnvelopeError) as err:
            _fly(setup, inp, python)
        messages.append(str(err.value))
    assert messages[0] == messages[1]
    assert "airspeed" in messages[0] and "t = 0.000" not in messages[0]  # mid-flight


def test_warm_up_compiles_the_signature_simulate_uses():
    """After `warm_up`, a flight adds no compiled signature (the suite's workers load it)."""
    from rotorwind.flight import sim_loop

    assert sim_loop.warm_up()
    before = len(sim_loop.run.signatures)
    setup, inp = _inputs(["case=case3", "case.duration_s=1"])
    _fly(setup, inp, python=False)
    assert len(sim_loop.run.signatures) == before


def test_short_wind_record_is_refused_before_the_loop_reads_it():
    """The compiled loop does not check its indices: a wind record shorter than the steps
    need is a ValueError naming it, not a read past the array."""
    setup, inp = _inputs(["case=case3", "case.duration_s=1"])
    sas = copy.deepcopy(inp.sas)
    with pytest.raises(ValueError, match="wind_half"):
        sim_module.simulate(
            inp.model, sas, inp.wind_half[:-2], inp.trim.state, inp.n_steps, setup.sim
        )
    with pytest.raises(ValueError, match="wind_left"):
        sim_module.simulate(
            inp.model, sas, inp.wind_half, inp.trim.state, inp.n_steps, setup.sim,
            wind_left=inp.wind_left[:-1],
        )  # fmt: skip
