"""DC/DC converter case (3.1): peak-current formulas, averaged model, observer, MPC loop."""

from dataclasses import replace

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from cases import dcdc_converter as dc
from robustsets.errors import InvalidInputError


def test_mode_curves_and_text_numbers():
    assert dc.beta_boundary(80.0) == pytest.approx(2 / 3)           # "boundary value 0.67"
    v = np.linspace(0, 90, 901)
    assert np.all(dc.beta_dcm_limit(v) > dc.beta_boundary(v))        # L_bd above L_bb
    # the formulas (3.1) and (3.2) agree on the boundary (3.3)
    for vv in (20.0, 55.0, 80.0):
        b = dc.beta_boundary(vv)
        p = dc.CONVERTER
        dcm = (p["n"] * p["V1"] - vv) * b * p["T"] / (2 * p["n"] * p["L"])
        assert dc.peak_current(b, vv) == pytest.approx(dcm)
        assert dc.peak_current(b + 1e-9, vv) == pytest.approx(dcm, rel=1e-6)
    # the curves (3.4)/(3.5) are where the peak current equals i_pk
    assert dc.peak_current(dc.beta_ccm_limit(85.0), 85.0) == pytest.approx(75.0)
    bd, p = dc.beta_dcm_limit(20.0), dc.CONVERTER
    assert (120 - 20.0) * bd * p["T"] / (2 * p["n"] * p["L"]) == pytest.approx(75.0)   # (3.1)
    assert bd > dc.beta_boundary(20.0)        # ... but there the converter is in CCM


def test_equilibrium_and_linearisation():
    i, b = dc.equilibrium_beta(80.0, 6.4)
    assert i == pytest.approx(25.0) and b == pytest.approx(0.59161, abs=1e-5)
    np.testing.assert_allclose(dc.averaged_ode(np.array([i, 80.0]), b, 6.4), 0.0, atol=1e-6)
    A, B, u0 = dc.linear_model(150e-6)
    assert u0 == pytest.approx(b)
    # ZOH model against a fine simulation of the linearised ODE
    from cases.nmpc_common import jacobians
    Ac, Bc = jacobians(lambda x, u: dc.averaged_ode(x, u[0], 6.4), [25.0, 80.0], [u0])
    sol = solve_ivp(lambda t, x: Ac @ x + Bc[:, 0] * 0.01, (0, 150e-6), [1.0, -2.0],
                    method="Radau", rtol=1e-11, atol=1e-12)
    np.testing.assert_allclose(A @ [1.0, -2.0] + B[:, 0] * 0.01, sol.y[:, -1], rtol=1e-6,
                               atol=1e-8)
    eig = dc.observer_eigenvalues()
    assert np.all(eig["observer"] < 0) and eig["plant"][0] < -1e5
    with pytest.raises(InvalidInputError, match="nominal"):
        dc.linear_model(150e-6, nominal="other")
    with pytest.raises(InvalidInputError, match="sampling"):
        dc.DCDCSetup(sampling="1ms")


def test_constraint_E1_is_the_ccm_peak_current():
    ocp, u0 = dc.make_ocp()
    for v, beta in ((60.0, 0.7), (80.0, 0.95), (30.0, 0.3)):
        x = np.array([0.0, v - 80.0])
        C = ocp.constraints(x, np.array([beta - u0]))
        p = dc.CONVERTER
        ccm = (p["n"] * p["V1"] - v) * (v + p["n"] * p["V1"] * beta) * p["T"] / (
            8 * p["n"] * p["L"] * p["V1"])
        # E1 = (ccm peak - 75 A) * 8 n L / T
        assert C[2] == pytest.approx((ccm - 75.0) * 8 * p["n"] * p["L"] / p["T"])
        assert C[0] == pytest.approx(beta - 1.0) and C[1] == pytest.approx(-beta)


def test_plant_substeps_match_stiff_integrator():
    beta, R = 0.55, 6.4
    i, v = 10.0, 70.0
    h = 1e-6
    for _ in range(300):
        i, v = dc._substep(i, v, beta, R, h)
    sol = solve_ivp(lambda t, x: dc.averaged_ode(x, beta, R), (0, 300e-6), [10.0, 70.0],
                    method="Radau", rtol=1e-10, atol=1e-10)
    np.testing.assert_allclose([i, v], sol.y[:, -1], rtol=2e-3)


@pytest.mark.parametrize("number", ["3.6", "3.7"])
def test_closed_loop_respects_peak_current(number):
    s = dc.SCENARIOS[number]
    s = replace(s, duration=8e-3, load_steps=tuple((min(t0, 2e-3), r) for t0, r in s.load_steps))
    run = dc.simulate(s)
    assert all(run.log.converged)
    assert np.all((run.beta >= 0) & (run.beta <= 1))
    ss = run.steady_state()
    assert np.max(run.peak[ss]) <= 75.0 + 1e-6                    # 75 A in steady state
    assert np.max(run.peak) <= 75.0 * 1.02                         # transient: observer error
    if number == "3.6":
        assert abs(run.v[-1] - 80.0) < 0.5                         # start-up reaches 80 V
    else:
        assert run.v[-1] < 60.0                                    # overload: voltage drops


def test_load_step_recovers_voltage_and_300us_reading():
    s = replace(dc.SCENARIOS["3.5"], duration=6e-3, load_steps=((0.0, 12.8), (2e-3, 6.4)))
    run = dc.simulate(s)
    assert abs(run.v[-1] - 80.0) < 0.5 and np.max(run.peak) < 75.0
    run3 = dc.simulate(replace(s, sampling="300us"))
    assert abs(run3.v[-1] - 80.0) < 0.5 and len(run3.t) == len(run.t) // 2
