"""Issue 14: RK4 at 100 Hz (sim.dt_s = 0.01, the default) against 200 Hz.

The wind record's grid (sim.wind_sample_s) does not depend on dt, so both flights see the same
wind and their difference is the integrator's (the estimates it moves: conf/sim/default.yaml,
`python -m rotorwind.flight.step_study`)."""

from __future__ import annotations

import numpy as np
import pytest

from rotorwind.flight.run import Setup, fly
from rotorwind.flight.step_study import _cfg

# max |x_100Hz - x_200Hz| per channel over case 3 shortened to 5 s, measured (u, v, w [m/s],
# phi, theta, psi [rad], p, q, r [rad/s], x, y, z [m]); the bound is 3x each
MEASURED = np.array(
    [9.9e-5, 3.2e-5, 8.4e-5, 7.0e-7, 3.2e-6, 1.4e-6, 5.3e-6, 2.5e-5, 3.2e-6, 8.2e-5, 6.7e-5, 1.4e-4]
)
MEASURED_ACCEL = 7.4e-4  # m/s^2


@pytest.fixture(scope="module")
def flights():
    over = ["case=case3", "case.duration_s=5"]
    return {
        dt: fly(Setup.from_config(_cfg("simulate", [*over, f"sim.dt_s={dt}"])), progress=False)
        for dt in (0.01, 0.005)
    }


def test_fastest_closed_loop_pole_is_inside_rk4_stability_at_100_hz(flights):
    """The closed loop's fastest pole (-126.6 1/s at the 30 m/s trim) times dt = 0.01 s is
    1.27, inside RK4's real stability interval (-2.785, 0)."""
    ev = flights[0.01].sas.closed_loop_eigenvalues()
    assert ev.real.min() == pytest.approx(-126.6, abs=0.5)
    assert np.abs(ev).max() * 0.01 < 2.785


def test_100_hz_flight_is_the_200_hz_flight(flights):
    """Same wind (bit for bit), states within 3x the measured difference per channel, and
    the two are not the same flight (the step did change)."""
    a, b = flights[0.01].result, flights[0.005].result
    np.testing.assert_array_equal(a.t, b.t)
    assert np.abs(a.wind - b.wind).max() == 0.0
    diff = np.abs(a.state - b.state).max(0)
    assert np.all(diff <= 3 * MEASURED), diff
    assert np.abs(a.accel - b.accel).max() <= 3 * MEASURED_ACCEL
    assert diff[0] > 0.1 * MEASURED[0]  # two integrations, not one flight compared with itself
    assert flights[0.01].log.meta["config"]["sim"]["dt_s"] == 0.01
