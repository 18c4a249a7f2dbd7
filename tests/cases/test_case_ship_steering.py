"""Ship steering case (2.87)-(2.90): model against Table I statements, MPC loop, readings."""

import math
from dataclasses import replace

import numpy as np
import pytest
from scipy.optimize import brentq

from cases import ship_steering as ss
from robustsets.errors import InvalidInputError


def test_table_one_statements():
    p = ss.SHIP_PARAMETERS
    # "maximum speed of .25 nm/min for a maximum thrust of 0.215 nm/min^2"
    assert 0.215 / p["f"] == pytest.approx(0.25)
    # "for maximal rudder angle of 35 deg, the stationary rate of turn is 1 deg/sec"
    rate = brentq(lambda r: -p["a"] * r - p["b"] * r**3 + p["c"] * math.radians(35), 0, 5)
    assert math.degrees(rate) / 60 == pytest.approx(1.0, abs=0.1)
    f = ss.ship_ode(np.array([0, 0, 0.3, 0.5, 0.2]), np.array([0.1, 0.1]))
    side = -0.0375 * 0.5
    np.testing.assert_allclose(f, [0.2 * math.cos(0.3) - side * math.sin(0.3),
                                   0.2 * math.sin(0.3) + side * math.cos(0.3), 0.5,
                                   -1.084 * 0.5 - 0.62 * 0.125 + 0.3553,
                                   -0.86 * 0.2 - 0.067 * 0.25 + 0.1])


def test_time_step_readings_and_smoothing():
    assert ss.ShipSetup().T == pytest.approx(0.1)
    assert ss.ShipSetup(time_step="0.1s").T == pytest.approx(0.1 / 60)
    with pytest.raises(InvalidInputError, match="time_step"):
        ss.ShipSetup(time_step="1s")
    ocp = ss.make_ocp(replace(ss.ShipSetup(), N=5))
    # smoothed thrust cost: 10 (u^2 + eps^2)^(3/4) -> 10 |u|^1.5 away from 0, finite at 0
    x = np.zeros(5)
    for ut in (-0.2, 0.0, 0.15):
        L = ocp.stage_cost(x, np.array([0.3, ut]))
        assert L == pytest.approx(0.009 + 10 * (ut**2 + 1e-4) ** 0.75)
    assert abs(10 * (0.15**2 + 1e-4) ** 0.75 - 10 * 0.15**1.5) < 0.05
    # Euler model (the MPC's prediction)
    xn = ocp.dynamics(np.array(ss.ShipSetup().x0), np.array([0.3, 0.1]))
    ref = np.array(ss.ShipSetup().x0) + 0.1 * ss.ship_ode(np.array(ss.ShipSetup().x0),
                                                          np.array([0.3, 0.1]))
    np.testing.assert_allclose(xn, ref)


def test_short_horizon_closed_loop_both_solvers():
    s = ss.ShipSetup(N=70, steps=6)
    runs = ss.compare_solvers(s)
    for r in runs.values():
        assert all(r.log.converged)
        assert np.all((r.u[:, 0] >= 0.02 - 1e-9) & (r.u[:, 0] <= 0.61 + 1e-9))
        assert np.all(np.abs(r.u[:, 1]) <= 0.215 + 1e-9)
    a, b = runs["inpa"], runs["sqp"]
    assert abs(a.cost - b.cost) <= 1e-5 * b.cost
    np.testing.assert_allclose(a.x, b.x, atol=1e-6)
    # the ship turns left (positive rudder only) and approaches the origin
    assert a.x[-1, 2] > a.x[0, 2]
    assert np.hypot(*a.first_plan[-1, :2]) < np.hypot(*a.x[0, :2])
