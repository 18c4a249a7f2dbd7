"""Issue 17 on the project's own closed loops: the DC/DC cascade and the ship's slow steps."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from cases import dcdc_converter as dc
from cases import ship_steering as ship
from controllers.nmpc import InPASQP


def _per_step(setup: dc.DCDCSetup, solver: str, ne_warm_start: bool = True
              ) -> tuple[np.ndarray, np.ndarray]:
    old = InPASQP.ne_warm_start
    InPASQP.ne_warm_start = ne_warm_start
    try:
        run = dc.simulate(setup, solver)
    finally:
        InPASQP.ne_warm_start = old
    return np.array(run.log.iterations[1:]), run.beta


@pytest.mark.slow
@pytest.mark.parametrize("scenario", ["3.5", "3.6", "3.7"])
@pytest.mark.parametrize("sampling", ["150us", "300us"])
def test_dcdc_inpa_needs_no_more_qp_solves_than_sqp(scenario, sampling):
    setup = dataclasses.replace(dc.SCENARIOS[scenario], sampling=sampling)
    inpa, beta_i = _per_step(setup, "inpa")
    sqp, beta_s = _per_step(setup, "sqp")
    assert inpa.mean() <= sqp.mean() + 1e-12
    # the same closed loop (both converge to the same MPC solutions)
    np.testing.assert_allclose(beta_i, beta_s, atol=1e-5)


@pytest.mark.slow
def test_dcdc_overload_cascade_is_gone():
    """300 µs overload: InPA made 9.26 QP solves per step (SQP 4.42) before the fix."""
    setup = dataclasses.replace(dc.SCENARIOS["3.7"], sampling="300us")
    inpa, _ = _per_step(setup, "inpa")
    no_ne, _ = _per_step(setup, "inpa", ne_warm_start=False)
    assert inpa.mean() < 4.42
    assert inpa.mean() <= no_ne.mean()  # the NE-corrected start helps again
    assert inpa.max() <= 13


@pytest.fixture(scope="module")
def ship_merit_run():
    """The ship loop under the solvers' defaults (projection, ℓ1 merit): the reference."""
    return ship.simulate(ship.ShipSetup(globalization="merit"), "inpa")


@pytest.mark.slow
@pytest.mark.parametrize("solver", ["inpa", "sqp"])
def test_ship_loop_qp_solves_per_step_are_capped(solver, ship_merit_run):
    """Issue 17 item 3: steps 28-38 needed 316-503 QP solves under the merit rule."""
    run = ship.simulate(ship.ShipSetup(), solver)
    it = np.array(run.log.iterations[1:])
    assert all(run.log.converged)
    assert it.max() <= 50
    assert it.max() <= 10 * np.median(it)
    # the same closed loop as under the old rule, to plotting accuracy.  Measured: states
    # within 2.7e-4 of their ranges; the thrust within 1.3e-3 of its range (2.8e-4
    # nm/min^2, one step: at step 34 the filter run reaches another local minimum of
    # that step's problem, 3e-5 lower in cost, both KKT points to 1e-12)
    ref = ship_merit_run
    span_x = np.ptp(ref.x, axis=0)
    span_u = np.ptp(ref.u, axis=0)
    assert np.all(np.abs(run.x - ref.x).max(axis=0) <= 1e-3 * span_x)
    assert np.all(np.abs(run.u - ref.u).max(axis=0) <= 2e-3 * span_u)
    assert run.cost == pytest.approx(ref.cost, rel=1e-4)
