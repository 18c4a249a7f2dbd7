"""Fixed-complexity RPI zonotopes by the containment LP (rpi_zonotope, mrpi(order=)) and
the tube MPC built on them.

Every RPI claim is checked independently of the LP that produced it: closed-form zonotope
support functions in many random directions (``h_Z(d) >= h_Z(A_Kᵀ d) + h_W(d)``), the
exact facet check through ``to_polytope()`` at n <= 4, and the separate containment LP
of the tube MPC.  Containment of F_∞ is checked against a long truncated sum F_s, the
certified distance against F_s plus its tail bound.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import robustsets as rs
from cases.chain_of_masses import chain_of_masses
from controllers import TubeMPC, simulate
from controllers.robust import Adversarial, LinearPlant, UniformInW
from controllers.robust.tube import _zonotope_tube_certified
from robustsets.errors import InvalidInputError, NotConvergedError
from robustsets.invariance import modal_generators, rpi_zonotope
from robustsets.invariance.modal_zonotope import polygon_factor
from robustsets.invariance.mrpi_zonotope import tail_bound
from robustsets.tolerance import DEFAULT

STEPS = 300


def _rpi_violation(A, W, Z, rng, count=3000):
    """max over random unit d of h_{A Z ⊕ W}(d) − h_Z(d) (must be <= 0 for an RPI Z)."""
    D = rng.normal(size=(count, A.shape[0]))
    D /= np.linalg.norm(D, axis=1)[:, None]
    lhs = np.asarray(Z.support(D @ A)) + np.asarray(W.support(D))
    return float(np.max(lhs - np.asarray(Z.support(D))))


def _truncated_sum(A, W, s):
    """F_s(W_0) = ⊕_{t<s} A^t W_0 and the centre (I − A)^{-1} c_W."""
    n = A.shape[0]
    blocks, X = [], W.generators
    for _ in range(s):
        blocks.append(X)
        X = A @ X
    c = np.linalg.solve(np.eye(n) - A, W.center)
    return rs.Zonotope(c, np.hstack(blocks)), c


def _random_schur(seed, n, rho=0.9):
    M = np.random.default_rng(seed).normal(size=(n, n))
    return rho * M / np.max(np.abs(np.linalg.eigvals(M)))


def _chain(n):
    c = chain_of_masses(n)
    return c, c.A + c.B @ c.K


def _exact_rpi(A, W, Z, tol=1e-9):
    """Facet check of A Z ⊕ W ⊆ Z through Z's H-representation (low dimension)."""
    P = Z.to_polytope()
    Af, bf = P.A, P.b
    lhs = np.asarray(Z.support(Af @ A)) + np.asarray(W.support(Af))
    return bool(np.all(lhs <= bf + tol * np.maximum(1.0, np.abs(bf))))


# ------------------------------------------------------------------- the modal template
@pytest.mark.parametrize("m", [2, 3, 5, 8])
@pytest.mark.parametrize("theta", [0.05, 0.3, 1.0, 2.9])
def test_polygon_factor_is_the_l1_row_sum_of_the_exact_representation(m, theta):
    """ρ R(θ) g_j written in the 2m-gon's generators (a 2x2 solve per generator): the
    largest row sum of |coefficients| equals the closed form of polygon_factor."""
    rho = 0.93
    ang = np.pi * np.arange(m) / m
    Gp = np.vstack([np.cos(ang), np.sin(ang)])
    R = rho * np.array([[np.cos(theta), -np.sin(theta)], [np.sin(theta), np.cos(theta)]])
    coeff = np.zeros((m, m))
    for j in range(m):
        v = R @ Gp[:, j]
        phi = math.atan2(v[1], v[0]) % np.pi               # direction modulo the sign
        k = int(phi // (np.pi / m)) % m
        pair = np.column_stack([Gp[:, k], Gp[:, (k + 1) % m] * (-1 if k + 1 == m else 1)])
        a = np.linalg.solve(pair, v)
        coeff[k, j] += abs(a[0])
        coeff[(k + 1) % m, j] += abs(a[1])
    # row i collects the images landing on generator i; all rows share the same sum
    assert coeff.sum(axis=0).max() == pytest.approx(polygon_factor(rho, theta, m), rel=1e-9)


def test_modal_generators_contract_every_plane():
    c, AK = _chain(8)
    G = modal_generators(AK)
    assert G.shape[0] == 8 and 8 <= G.shape[1] <= 3 * 8
    np.testing.assert_allclose(np.linalg.norm(G, axis=0), 1.0)
    G4 = modal_generators(AK, 4)
    assert G4.shape[1] == 32
    with pytest.raises(InvalidInputError, match="modal template needs"):
        modal_generators(AK, 1)


# ---------------------------------------------------------------- RPI, independently
@pytest.mark.parametrize("n", [2, 4, 6, 8])
@pytest.mark.parametrize("head", [0, "auto"])
def test_chain_rpi_zonotope_is_rpi_by_support_functions(n, head):
    c, AK = _chain(n)
    order = 4 if head == "auto" else 3
    Z, res = rpi_zonotope(AK, c.W, order=order, head=head, return_diagnostics=True)
    assert Z.num_generators <= order * n
    assert _rpi_violation(AK, c.W, Z, np.random.default_rng(n)) <= 1e-12
    # the certificate as reported: non-negative row slack, a rounding-level residual,
    # scalings no larger than the LP's
    assert np.all(res.slack >= 0) and res.residual <= 1e-10
    assert res.scale <= 1 + 1e-6
    assert res.status == "approximation" and math.isfinite(res.error_bound)


@pytest.mark.parametrize("n", [2, 4])
def test_chain_rpi_zonotope_exact_facet_check(n):
    c, AK = _chain(n)
    Z = rpi_zonotope(AK, c.W, order=2)
    assert _exact_rpi(AK, c.W, Z)


def test_tube_containment_lp_certifies_the_result():
    """The tube MPC's own containment LP (the same sufficient condition, solved afresh
    on Z's generators) accepts the set, and rejects it shrunk by 10 %."""
    c, AK = _chain(4)
    Z = rpi_zonotope(AK, c.W, order=3)
    assert _zonotope_tube_certified(AK, Z, c.W, DEFAULT)
    small = rs.Zonotope(Z.center, 0.9 * Z.generators)
    assert not _zonotope_tube_certified(AK, small, c.W, DEFAULT)
    assert _rpi_violation(AK, c.W, small, np.random.default_rng(0)) > 0


@pytest.mark.parametrize("seed", range(6))
def test_random_systems_rpi_and_contain_f_inf(seed):
    n = 3 + seed % 3
    A = _random_schur(seed, n, rho=0.85)
    rng = np.random.default_rng(seed)
    W = rs.Zonotope(rng.normal(size=n) * 0.1, 0.1 * rng.normal(size=(n, n + 1)))
    Z, res = rpi_zonotope(A, W, order=4, head="auto", return_diagnostics=True)
    assert _rpi_violation(A, W, Z, rng) <= 1e-12
    if n <= 4:
        assert _exact_rpi(A, W, Z)
    Fs, c = _truncated_sum(A, W, 300)
    np.testing.assert_allclose(Z.center, c)
    D = rng.normal(size=(2000, n))
    hz, hf = np.asarray(Z.support(D)), np.asarray(Fs.support(D))
    assert np.all(hf <= hz + 1e-12)                      # F_s ⊆ F_∞ ⊆ Z
    # certified distance: Z ⊆ F_∞ ⊕ r B_∞ ⊆ F_s ⊕ (tail + r) B_∞
    tail = tail_bound(A, W.generators, 300)
    l1 = np.abs(D).sum(axis=1)
    assert np.all(hz <= hf + (res.error_bound + tail) * l1 + 1e-12)


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(0, 10_000), n=st.integers(2, 6), rho=st.floats(0.3, 0.97),
       q=st.integers(1, 7), log_scale=st.floats(-3, 1), head=st.sampled_from([0, "auto"]))
def test_property_rpi_for_random_schur_matrices(seed, n, rho, q, log_scale, head):
    """Random Schur A, W with 1..7 generators (flat ones too) of any size."""
    A = _random_schur(seed, n, rho)
    rng = np.random.default_rng(seed)
    W = rs.Zonotope(0.1 * rng.normal(size=n), 10 ** log_scale * rng.normal(size=(n, q)))
    try:
        Z, res = rpi_zonotope(A, W, order=6, head=head, return_diagnostics=True)
    except InvalidInputError:  # ill-conditioned eigenvectors or a large minimal template
        return
    D = rng.normal(size=(2000, n))
    hz = np.asarray(Z.support(D)) - D @ Z.center
    viol = np.asarray(Z.support(D @ A)) + np.asarray(W.support(D)) - np.asarray(Z.support(D))
    assert np.all(viol <= 1e-12 * np.maximum(hz, 1.0))
    assert np.all(res.slack >= 0)


def test_f_inf_inside_for_chains_and_head_shrinks_the_bound():
    c, AK = _chain(6)
    Fs, _ = _truncated_sum(AK, c.W, 600)
    D = np.random.default_rng(3).normal(size=(2000, 6))
    bounds = []
    for order in (4, 16):
        Z, res = rpi_zonotope(AK, c.W, order=order, head="auto", return_diagnostics=True)
        assert np.all(np.asarray(Fs.support(D)) <= np.asarray(Z.support(D)) + 1e-12)
        bounds.append(res.error_bound)
    assert bounds[1] < bounds[0]


# ------------------------------------------------------------------ mrpi(order=k)
def test_mrpi_order_on_the_chain_is_rpi_with_honest_diagnostics():
    c, AK = _chain(6)
    F = rs.mrpi(AK, c.W, 1e-3, representation="zonotope")
    Z, res = rs.mrpi(AK, c.W, 1e-3, representation="zonotope", order=3,
                     return_diagnostics=True)
    assert Z.num_generators <= 18 < F.num_generators
    assert res.status == "approximation" and res.error_bound > 1e-3
    assert "ε-bound no longer holds" in res.message and "containment-LP" in res.message
    D = np.random.default_rng(5).normal(size=(2000, 6))
    assert np.all(np.asarray(Z.support(D)) >= np.asarray(F.support(D)) - 1e-3 *
                  np.abs(D).sum(axis=1))            # F ⊆ F_∞ ⊕ εB and F_∞ ⊆ Z
    assert _rpi_violation(AK, c.W, Z, np.random.default_rng(6)) <= 1e-12
    # the certified bound holds against the ε-approximation: Z ⊆ F ⊕ r B_∞
    assert np.all(np.asarray(Z.support(D)) <= np.asarray(F.support(D)) +
                  res.error_bound * np.abs(D).sum(axis=1) + 1e-12)


def test_mrpi_order_rotation_loop_that_facet_scaling_cannot_handle():
    rot = 0.95 * np.array([[np.cos(1.2), -np.sin(1.2)], [np.sin(1.2), np.cos(1.2)]])
    A = np.kron(np.eye(3), rot)
    W = rs.Zonotope.from_box(-0.1 * np.ones(6), 0.1 * np.ones(6))
    Z = rs.mrpi(A, W, 1e-3, order=3)
    assert Z.num_generators <= 18
    assert _rpi_violation(A, W, Z, np.random.default_rng(1)) <= 1e-12


# ---------------------------------------------------------------------- bad input
def test_bad_input_gives_typed_errors():
    c, AK = _chain(4)
    for bad in (0.5, 0, -1, float("nan")):
        with pytest.raises(InvalidInputError, match="order"):
            rpi_zonotope(AK, c.W, order=bad)
        with pytest.raises(InvalidInputError, match="order"):
            rs.mrpi(AK, c.W, 1e-3, representation="zonotope", order=bad)
    with pytest.raises(InvalidInputError, match="modal template needs"):
        rpi_zonotope(AK, c.W, order=1)
    with pytest.raises(InvalidInputError, match="zero column"):
        rpi_zonotope(AK, c.W, template=np.c_[np.eye(4), np.zeros(4)])
    with pytest.raises(InvalidInputError, match="head"):
        rpi_zonotope(AK, c.W, order=3, head=-1)
    with pytest.raises(InvalidInputError, match="needs order"):
        rpi_zonotope(AK, c.W, head="auto")
    with pytest.raises(InvalidInputError, match="Zonotope"):
        rpi_zonotope(AK, c.W_polytope)
    with pytest.raises(InvalidInputError, match="dimension"):
        rpi_zonotope(AK, rs.Zonotope.from_box(-np.ones(2), np.ones(2)))
    with pytest.raises(rs.errors.UnstableSystemError):
        rpi_zonotope(np.eye(4), c.W)
    # an infeasible template: the axes are not contracted by a lightly damped rotation
    with pytest.raises(NotConvergedError, match="infeasible"):
        rpi_zonotope(AK, c.W, template=np.eye(4))


def test_point_disturbance_gives_the_fixed_point():
    A = np.diag([0.5, -0.3])
    W = rs.Zonotope([0.2, 0.1], np.zeros((2, 0)))
    Z = rpi_zonotope(A, W, order=2)
    assert Z.num_generators == 0
    np.testing.assert_allclose(Z.center, np.linalg.solve(np.eye(2) - A, [0.2, 0.1]))


# ------------------------------------------------------------- tube MPC, closed loop
def _closed_loops(ctrl, c):
    plant = LinearPlant(c.A, c.B)
    omega = ctrl.omega
    gens = [UniformInW(c.W), Adversarial(c.W, omega.closed_loop(c.K), omega.g)]
    out = []
    for i, gen in enumerate(gens):
        sim = simulate(ctrl, plant, c.x0(0.1), STEPS, gen, seed=10 + i)
        out.append((sim.violations, sim.min_margin))
    return out


@pytest.mark.parametrize("n, order", [(4, 4), (6, 8)])
def test_tube_mpc_with_tube_order_has_no_violation(n, order):
    c = chain_of_masses(n)
    ctrl = TubeMPC(c.A, c.B, c.K, c.W, c.Omega, N=10, mrpi_epsilon=1e-2,
                   representation="zonotope", tube_order=order)
    assert ctrl.Z.num_generators <= order * n
    assert _rpi_violation(ctrl.AK, c.W, ctrl.Z, np.random.default_rng(n)) <= 1e-12
    for viol, margin in _closed_loops(ctrl, c):
        assert viol == 0 and margin >= -1e-7


@pytest.mark.slow
def test_tube_mpc_chain8_with_tube_order():
    c = chain_of_masses(8)
    ctrl = TubeMPC(c.A, c.B, c.K, c.W, c.Omega, N=10, mrpi_epsilon=1e-2,
                   representation="zonotope", tube_order=32)
    assert ctrl.Z.num_generators <= 256
    for viol, margin in _closed_loops(ctrl, c):
        assert viol == 0 and margin >= -1e-7
