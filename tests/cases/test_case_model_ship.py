"""Model ship case (3.2): models, readings, LMPC/NLMPC loops and the delay compensation."""

import math
from dataclasses import replace

import numpy as np
import pytest

from cases import model_ship as ms
from cases.nmpc_common import SLSQPReference, jacobians
from robustsets.errors import InvalidInputError


def test_plant_equations_as_printed():
    x = np.array([0.3, 0.1, 0.45, 0.02, -0.05])
    d = 10.0
    p = ms.SHIP_TABLE
    f = ms.plant_ode(x, d, 300.0)
    e, psi, u, v, r = x
    assert f[0] == pytest.approx(u * math.sin(psi) + v * math.cos(psi))
    assert f[1] == pytest.approx(r)
    assert f[3] == pytest.approx((-38 * u * r - 20.5 * v - 0.835 * r - 24.2 * abs(v) * v
                                  + (-0.0298 + 1.435e-4 * 350) * d) / (38 + 17.5))
    assert f[4] == pytest.approx((1.1965 * v - 1.2522 * r + (0.0227 - 1.0002e-4 * 350) * d)
                                 / (2.7 + 1.2))
    assert f[2] == pytest.approx((38 * v * r + 3.0211 * u - 12.9059 * u * u + 2.7759 * u**3
                                  + 1.8902e-5 * 300**2) / (38 + 6.8558))
    assert p["m"] == 38.0


def test_readings_surge_units_and_kinematics():
    Up = ms.steady_propeller_speed(0.5)
    assert Up == pytest.approx(269.1, abs=0.1)
    f = ms.plant_ode(np.array([2.0, 0.0, 0.5, 0.0, 0.0]), 0.0, Up)
    np.testing.assert_allclose(f, 0.0, atol=1e-12)                # x0 is an equilibrium
    # rudder effectiveness of (3.26) per degree ~ (3.28) per radian
    A, B = jacobians(lambda x, u: ms.mpc_ode(x, u), np.zeros(4), np.zeros(1))
    per_rad_plant = (0.0227 - 1.0002e-4 * 350) / 3.9 * 180 / math.pi
    assert np.sign(per_rad_plant) == np.sign(B[1, 0])
    assert 0.5 < per_rad_plant / B[1, 0] < 2.0
    # printed (3.28) kinematics: the origin is not an equilibrium
    assert ms.mpc_ode(np.zeros(4), np.zeros(1), kinematics="printed")[2] == pytest.approx(0.4)
    np.testing.assert_allclose(ms.mpc_ode(np.zeros(4), np.zeros(1)), 0.0)
    with pytest.raises(InvalidInputError, match="x0"):
        ms.ModelShipSetup(x0=(0, 0, 2, 0))


def test_nlmpc_solution_matches_slsqp():
    s = ms.ModelShipSetup()
    ocp = ms.make_ocp(s)
    from controllers import InPASQP
    x0 = np.array([0.01, -0.02, 0.3, 0.05])
    r1 = InPASQP(ocp, tol=1e-9).solve(x0)
    r2 = SLSQPReference(ocp, tol=1e-14).solve(x0)
    assert abs(r1.objective - r2.objective) <= 1e-6 * r2.objective
    np.testing.assert_allclose(r1.u, r2.u, atol=1e-4)


def test_closed_loops_respect_rudder_bound_and_converge():
    for c in ("nlmpc", "lmpc"):
        lp = ms.simulate(ms.ModelShipSetup(controller=c, duration=3.0))
        assert np.all(np.abs(lp.delta) <= ms.DELTA_MAX + 1e-9)
        assert all(lp.log.converged)
        assert lp.x[-1, 0] < 2.0 and np.any(np.abs(np.degrees(lp.delta)) > 29.9)


def test_delay_compensation_reduces_rudder_oscillation():
    base = ms.ModelShipSetup(duration=5.0, delay=0.3, x0=(0.5, 0.0, 0.5, 0.0, 0.0))
    plain = ms.simulate(base)
    comp = ms.simulate(replace(base, compensate=True))
    tv0, tv1 = plain.rudder_total_variation, comp.rudder_total_variation
    assert tv1 < 0.8 * tv0                        # measured: 2.0 vs 3.1 rad
    assert abs(comp.x[-1, 0]) < 0.5               # and it still closes in on the path
