"""Tube MPC (Mayne, Seron & Raković 2005), and the certification of a zonotope tube.

At each step a nominal MPC problem whose initial nominal state is a decision variable,
and the nominal input plus a feedback on the deviation: error e = x − y ∈ Z (an RPI set
of e+ = A_K e + w, w ∈ W; default the mRPI outer approximation ``rs.mrpi``); nominal
constraints (v, y) ∈ Ω ⊖ [K; I] Z (= U ⊖ K Z and X ⊖ Z for Ω = U × X), y_N ∈ Y_f,
x ∈ y_0 ⊕ Z (5.46); u = v_0* + K (x − y_0*) (5.47).  A given zonotope tube is certified
robust invariant by the zonotope-containment LP (``_zonotope_tube_certified``).

The nominal problem is one cvxpy DPP problem (parameter: the measured state), built
once and warm started, solved by Clarabel or OSQP (:mod:`controllers.robust._tube_nominal`,
shared with the MRIA tube).  :class:`MRIATubeMPC`, the MRIA-based tube MPC of 5.4
(5.41)–(5.47), lives in :mod:`controllers.robust.mria_tube` and is re-exported here.
"""


from __future__ import annotations

import warnings
from typing import Any, cast

import numpy as np

from robustsets import Polytope, Zonotope
from robustsets.errors import InfeasibleError, InvalidInputError
from robustsets.lp import LinearProgram
from robustsets.tolerance import Tolerance, resolve
from robustsets.validation import as_vector, check_choice, tolerance_argument

from ..lqr import check_weights
from ._tube_nominal import _TUBE_SOLVERS, _margin, _nominal_terminal, _NominalProblem
from .constraints import (
    SetLike,
    backward_region,
    disturbance_set,
    halfspaces,
    hrep_support,
    mixed_constraints,
    require_schur,
    system_matrices,
)
from .mria_tube import MRIATubeMPC

__all__ = ["TubeMPC", "MRIATubeMPC"]


class TubeMPC:
    r"""Tube MPC of Mayne, Seron & Raković (2005) with the (u, x) constraints of (4.2).

    Parameters
    ----------
    A : (n, n) array_like
        State matrix.
    B : (n, m) array_like
        Input matrix.
    K : (m, n) array_like
        Tube feedback, u = v + K (x − y); A_K = A + B K must be Schur stable.
    W : ConvexSet
        Disturbance set in R^n.  A Polytope or a Zonotope for the default tube and for a
        zonotope Z; any other :class:`robustsets.ConvexSet` (known by its support
        function) only together with a Polytope tube Z, checked by support functions.
    Omega : Polytope
        Mixed constraints on (u, x) in R^{m+n}, u first (4.2).
    N : int
        Horizon (>= 1).
    Q : (n, n) array_like, optional
        Nominal stage state weight (default identity).
    R : (m, m) array_like, optional
        Nominal stage input weight (default identity).
    P : (n, n) array_like, optional
        Nominal terminal weight (default the Riccati solution of (A, B, Q, R)).
    Z : Polytope or Zonotope, optional
        The tube, RPI for e+ = A_K e + w.  A given Z is checked: a Polytope by one LP per
        facet (A_K Z ⊕ W ⊆ Z), a Zonotope by the zonotope-containment LP of Sadraddini &
        Tedrake (2019) (a sufficient condition; W a Zonotope, or a Polytope with few
        vertices).  Default ``rs.mrpi(A_K, W, epsilon=mrpi_epsilon,
        representation=representation)``, RPI by construction (Raković et al. 2005).
    terminal_set : Polytope, optional
        Y_f, positively invariant for y+ = A_K y inside the tightened constraints
        (default: the maximal one, ``rs.max_rpi``).
    mrpi_epsilon : float
        ε of the default tube.
    representation : {"auto", "polytope", "zonotope"}
        Representation of the default tube (passed to ``rs.mrpi``); ``"zonotope"`` is the
        one that scales to 10-state plants.
    tube_order : float, optional
        Zonotope route: a default tube of at most ``tube_order · n`` generators
        (``rs.mrpi(..., order=)``: the smaller of a re-scaled reduction and
        ``F_j ⊕ T``, j exact terms plus an RPI tail from the containment LP of
        :func:`robustsets.invariance.rpi_zonotope`).  It is RPI and contains F_∞ but is
        larger than the ε-approximation, so the constraints are tightened more; fewer
        generators mean fewer QP variables per step.  Measured on the chain of masses
        (W the box 0.01, ``|u| <= 1``): feasible from order 4 at n = 4 (16 generators,
        ``|u|`` tightened by 0.85), 8 at n = 6 (48 generators), about 20 at n = 8
        (160), 24 at n = 10 (240) and 32 at n = 12 (384); the full ε = 0.01 tube has
        292 / 504 / 664 / 900 / 1116 generators there.  The QP step falls less than
        in proportion to the generators (interleaved timings on a loaded 2-core
        machine: 1.7–3.4 times faster at n = 4–12, e.g. 30 ms to 17 ms at n = 8), and
        the larger tube shrinks the region of attraction.  A tube too large for Ω raises
        InfeasibleError naming the order.
    solver : {"clarabel", "osqp"}
        QP solver behind cvxpy.
    eps : float
        Absolute and relative tolerance of OSQP.
    tolerance : Tolerance, optional
        Tolerance policy.
    terminal_options : dict, optional
        Keyword arguments of ``rs.max_rpi`` for the default Y_f.
    tol : Tolerance, optional
        Deprecated spelling of ``tolerance``.

    Raises
    ------
    InvalidInputError
        Bad shapes or options, a Z that is not (certified) RPI, a bad terminal set.
    InfeasibleError
        The tube is too large for Ω (Ω ⊖ [K; I] Z empty).
    UnstableSystemError
        A_K not Schur stable.

    Notes
    -----
    ``u = ctrl(x)`` solves (5.46) with x ∈ y_0 ⊕ Z and returns (5.47)
    u = v_0* + K (x − y_0*); the optimal nominal state and input are in
    :attr:`last_nominal`.  Every closed-loop state stays in y_0*(k) ⊕ Z and the
    constraints hold for all w ∈ W.  Offline: the tube (mRPI), the tightening
    ḡ = g − h_Z(G_u K + G_x) (one batched support evaluation), the terminal set
    (LPs).  Online: one QP of N (n + m) + n variables (plus p for a zonotope tube with p
    generators, whose membership x − y_0 = c + G ξ, ‖ξ‖∞ <= 1 replaces its facets);
    no set operation.
    """

    def __init__(self, A: Any, B: Any, K: Any, W: SetLike, Omega: Polytope, N: int,
                 Q: Any = None, R: Any = None, *, P: Any = None, Z: SetLike | None = None,
                 terminal_set: Polytope | None = None, mrpi_epsilon: float = 1e-4,
                 representation: str = "auto", tube_order: float | None = None,
                 solver: str = "clarabel", eps: float = 1e-7,
                 tolerance: Tolerance | None = None, terminal_options: dict | None = None,
                 tol: Tolerance | None = None):
        self.tolerance = t = resolve(tolerance_argument("TubeMPC", tolerance, tol=tol))
        self.A, self.B, self.K = system_matrices(A, B, K)
        n, m = self.B.shape
        self.n, self.m = n, m
        if isinstance(N, bool) or not isinstance(N, (int, np.integer)) or N < 1:
            raise InvalidInputError(f"N must be a positive integer; got {N!r}")
        self.N = int(N)
        check_choice("solver", solver, _TUBE_SOLVERS)
        check_choice("representation", representation, ("auto", "polytope", "zonotope"))
        self.W = disturbance_set("W", W, n, t)
        self.AK = self.A + self.B @ self.K
        require_schur("A_K = A + B K", self.AK, t)
        self.omega = mixed_constraints(Omega, n, m, t)
        self.Omega = Omega
        generic = not isinstance(self.W, (Polytope, Zonotope))
        if generic and not isinstance(Z, Polytope):
            raise InvalidInputError(
                f"W: a {type(self.W).__name__} W (known only by its support function) needs "
                "a given Polytope tube Z: the default tube rs.mrpi needs the vertices or "
                "generators of W, and the zonotope-tube check needs them too")
        if Z is None:
            from robustsets import mrpi
            Z = mrpi(self.AK, self.W, epsilon=mrpi_epsilon, representation=representation,
                     order=tube_order)
            given = False
        else:
            given = True
        if not isinstance(Z, (Polytope, Zonotope)) or Z.dim != n:
            raise InvalidInputError(f"Z must be a Polytope or a Zonotope in R^{n}")
        self.Z = Z
        if isinstance(Z, Polytope):
            Hz, hz = halfspaces(Z, t)
            lhs = hrep_support(Hz, hz, Hz @ self.AK, t) + np.asarray(self.W.support(Hz))
            if np.any(lhs > hz + 10 * _margin(hz, t)):
                raise InvalidInputError("Z is not robust positively invariant: A_K Z ⊕ W ⊄ Z")
        elif given and not _zonotope_tube_certified(
                self.AK, Z, cast(Polytope | Zonotope, self.W), t):
            raise InvalidInputError(
                "Z: the zonotope-containment LP could not certify A_K Z ⊕ W ⊆ Z (a "
                "sufficient condition); pass an RPI zonotope, e.g. from rs.mrpi(A_K, W, "
                "representation='zonotope')")
        GK = self.omega.closed_loop(self.K)
        self.gbar = self.omega.g - np.asarray(Z.support(GK), dtype=float)
        if np.any(self.gbar < -t.feasibility):
            hint = "" if given or tube_order is None or not isinstance(Z, Zonotope) else (
                f" (the order-{tube_order:g} tube with {Z.num_generators} generators "
                f"tightens a row by {float(np.max(-self.gbar / self.omega.g)) + 1:.3g} "
                "times its bound; raise tube_order or leave it None)")
            raise InfeasibleError("the tightened constraints Ω ⊖ [K; I] Z are empty: the "
                                  "tube Z is too large for Ω" + hint)
        self.terminal_set = _nominal_terminal(self.AK, GK, self.gbar, terminal_set, t,
                                              terminal_options)
        self.Q, self.R, self.P = check_weights(Q, R, P, self.A, self.B, t)
        F, f = halfspaces(self.terminal_set, t)
        if isinstance(Z, Polytope):
            self._nominal = _NominalProblem(self.A, self.B, self.omega.Gu, self.omega.Gx,
                                            self.gbar, F, f, self.N, self.Q, self.R,
                                            self.P, -Hz, Hz, hz, solver, eps)
        else:
            self._nominal = _NominalProblem(self.A, self.B, self.omega.Gu, self.omega.Gx,
                                            self.gbar, F, f, self.N, self.Q, self.R,
                                            self.P, None, None, None, solver, eps,
                                            generators=(Z.center, Z.generators))
        self.last_nominal: tuple[np.ndarray, np.ndarray] | None = None
        self._region: Polytope | None = None

    @property
    def tol(self) -> Tolerance:
        """Deprecated alias of :attr:`tolerance` (the tolerance policy)."""
        warnings.warn("TubeMPC.tol is deprecated; use .tolerance", DeprecationWarning,
                      stacklevel=2)
        return self.tolerance

    def nominal_region(self) -> Polytope:
        """Initial nominal states y_0 for which the nominal problem is feasible.

        Returns
        -------
        Polytope
            The backward recursion of :func:`~controllers.robust.constraints.backward_region`
            on the nominal constraints (N projections from R^{n+m}; exponential in n —
            call it only in low dimension).
        """
        om = self.omega
        return backward_region(self.terminal_set, om.Gx, om.Gu,
                               np.broadcast_to(self.gbar, (self.N, self.gbar.size)),
                               self.A, self.B, self.tolerance)[0]

    def region_of_attraction(self) -> Polytope:
        """{x : (5.46) feasible} = (nominal region) ⊕ Z (cached).

        Returns
        -------
        Polytope
            The Minkowski sum; computed on first call (low dimension only).
        """
        if self._region is None:
            self._region = self.nominal_region() + self.Z
        return self._region

    def reset(self, x0: Any) -> tuple[np.ndarray, np.ndarray]:
        """Solve (5.46) at x0 (InfeasibleError outside the region).

        Parameters
        ----------
        x0 : (n,) array_like
            Measured state.

        Returns
        -------
        tuple of numpy.ndarray
            Nominal states (N+1, n) and inputs (N, m).
        """
        return self.solve(x0)

    def solve(self, x: Any) -> tuple[np.ndarray, np.ndarray]:
        """Optimal nominal states (N+1, n) and inputs (N, m) of (5.46) for state x.

        Parameters
        ----------
        x : (n,) array_like
            Measured state.

        Returns
        -------
        tuple of numpy.ndarray
            ``(Y, V)``; also stored in :attr:`last_nominal`.

        Raises
        ------
        InfeasibleError
            x lies outside the region of attraction.
        """
        xv = as_vector("x", x, size=self.n)
        Y, V = self._nominal.solve(xv)
        self.last_nominal = (Y, V)
        return Y, V

    def __call__(self, x: Any) -> np.ndarray:
        """(5.47): u = v_0* + K (x − y_0*).

        Parameters
        ----------
        x : (n,) array_like
            Measured state.

        Returns
        -------
        numpy.ndarray
            (m,) input.
        """
        xv = as_vector("x", x, size=self.n)
        Y, V = self.solve(xv)
        return np.asarray(V[0] + self.K @ (xv - Y[0]))


def _zonotope_in_zonotope(c1: np.ndarray, G1: np.ndarray, Z2: Zonotope,
                          tolerance: Tolerance) -> bool:
    r"""Sufficient LP test of ``Z(c1, G1) ⊆ Z2`` (Sadraddini & Tedrake 2019, Thm 3).

    Feasibility of ``G1 = G2 Γ``, ``c2 − c1 = G2 β``, ``‖[Γ, β]‖_∞ <= 1`` (largest row
    sum of absolute values) in Γ (p2 × q1), β (p2); with auxiliary bounds T >= |[Γ, β]|.
    One LP in 2 p2 (q1 + 1) variables.
    """
    G2, c2 = Z2.generators, Z2.center
    n, p2 = G2.shape
    q1 = G1.shape[1]
    k = q1 + 1                                   # columns of [Γ, β]
    nv = p2 * k                                  # entries of [Γ, β], row-major
    # equalities: G2 [Γ, β] = [G1, c2 − c1]  ->  for column j: G2 X[:, j] = rhs[:, j]
    rhs = np.hstack([G1, (c2 - c1)[:, None]])    # (n, k)
    Aeq = np.zeros((n * k, 2 * nv))
    for j in range(k):
        # X[i, j] sits at index i * k + j
        Aeq[j * n:(j + 1) * n, np.arange(p2) * k + j] = G2
    beq = rhs.T.reshape(-1)
    eye = np.eye(nv)
    rows_abs = np.vstack([np.hstack([eye, -eye]), np.hstack([-eye, -eye])])
    rows_sum = np.hstack([np.zeros((p2, nv)), np.kron(np.eye(p2), np.ones((1, k)))])
    A_ub = np.vstack([rows_abs, rows_sum])
    b_ub = np.r_[np.zeros(2 * nv), np.ones(p2)]
    lp = LinearProgram(A_ub, b_ub, Aeq, beq, tolerance=tolerance)
    return lp.minimize(np.zeros(2 * nv)).status == "optimal"


def _zonotope_tube_certified(AK: np.ndarray, Z: Zonotope, W: Polytope | Zonotope,
                             tolerance: Tolerance) -> bool:
    """Certify A_K Z ⊕ W ⊆ Z by the zonotope-containment LP (a sufficient condition).

    A Zonotope W gives one LP on the generators [A_K G_Z, G_W]; a Polytope W one LP per
    vertex v (A_K Z + v ⊆ Z for every vertex is equivalent by convexity).
    """
    G = AK @ Z.generators
    c = AK @ Z.center
    if isinstance(W, Zonotope):
        return _zonotope_in_zonotope(c + W.center, np.hstack([G, W.generators]), Z,
                                     tolerance)
    return all(_zonotope_in_zonotope(c + v, G, Z, tolerance) for v in W.vertices)
