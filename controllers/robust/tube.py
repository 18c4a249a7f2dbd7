"""Tube MPC (Mayne, Seron & Raković 2005) and the MRIA-based tube MPC of 5.4.

Both solve, at each step, a nominal MPC problem whose initial nominal state is a
decision variable, and apply the nominal input plus a feedback on the deviation:

TubeMPC
    error e = x − y ∈ Z (an RPI set of e+ = A_K e + w, w ∈ W; default the mRPI outer
    approximation ``rs.mrpi``); nominal constraints (v, y) ∈ Ω ⊖ [K; I] Z (= U ⊖ K Z and
    X ⊖ Z for Ω = U × X), y_N ∈ Y_f, x ∈ y_0 ⊕ Z (5.46); u = v_0* + K (x − y_0*) (5.47).

MRIATubeMPC (5.41)–(5.47)
    lifted state z = (x, w(k−1)), with w(k) = F w(k−1) + G v(k−1), v ∈ V, w ∈ W, and
    u = L x + M w(k−1) + v on the deviation; the tube is the MRIA set Γ* of (5.28)
    (``rs.mria``).  The nominal lifted state is taken as y = (y_x, 0): its disturbance
    part is zero, so the deviation z − y = (x − y_x, w(k−1)) follows exactly the lifted
    closed loop (5.19)–(5.21) for which Γ* is robust invariant (Thm 5.3.1), and
    z ∈ y ⊕ Γ* is kept for ever.  (With a free nominal disturbance part the deviation's
    disturbance component would no longer be w(k−1), and the invariance of Γ* under the
    state-dependent set g of (5.16) would not apply; this is the reading of "an analysis
    similar to [53]" in 5.4.)  The constraints are (u, x) ∈ Ω, tightened by the support
    function of Γ* along [G_u L + G_x, G_u M]; the measured w(k−1) is recovered from
    consecutive states by Remark 5.2.1, w(k−1) = C⁺(x(k) − A x(k−1) − B u(k−1)).

The nominal problem is one cvxpy DPP problem (parameter: the measured state), built
once and warm started, solved by Clarabel or OSQP.
"""

from __future__ import annotations

import warnings
from typing import Any

import numpy as np

from robustsets import Polytope, Zonotope
from robustsets.errors import (
    DimensionMismatchError,
    DisturbanceOutOfBoundsError,
    InfeasibleError,
    InvalidInputError,
    SolverError,
)
from robustsets.lp import LinearProgram
from robustsets.tolerance import Tolerance, resolve
from robustsets.validation import (
    as_matrix,
    as_square,
    as_vector,
    check_choice,
    tolerance_argument,
)

from ..lqr import check_weights, psd_factor
from .constraints import (
    SetLike,
    backward_region,
    default_terminal_set,
    disturbance_set,
    halfspaces,
    hrep_support,
    mixed_constraints,
    require_schur,
    system_matrices,
)

__all__ = ["TubeMPC", "MRIATubeMPC"]

_TUBE_SOLVERS = ("clarabel", "osqp")


def _margin(b: np.ndarray, tol: Tolerance) -> np.ndarray:
    return tol.feasibility * np.maximum(1.0, np.abs(b))


class _NominalProblem:
    """min Σ y_iᵀQy_i + v_iᵀRv_i + y_NᵀPy_N  s.t.  y+ = A y + B v, G_u v_i + G_x y_i <= ḡ,
    F y_N <= f, and the tube constraint on y_0 (θ: the measurement), as a cvxpy DPP problem.

    The tube constraint is ``Hy y_0 <= h0 − Hθ θ`` (an H-polytope tube), or, with
    ``generators`` = (c, G) of a zonotope tube, ``θ − y_0 = c + G ξ, ‖ξ‖∞ <= 1`` (Hy, h0
    unused; Hθ must then be None): p extra variables instead of the zonotope's
    (exponentially many) facets.
    """

    def __init__(self, A: np.ndarray, B: np.ndarray, Gu: np.ndarray, Gx: np.ndarray,
                 gbar: np.ndarray, F: np.ndarray, f: np.ndarray, N: int, Q: np.ndarray,
                 R: np.ndarray, P: np.ndarray, Hy: np.ndarray | None,
                 Htheta: np.ndarray | None, h0: np.ndarray | None, solver: str, eps: float,
                 generators: tuple[np.ndarray, np.ndarray] | None = None) -> None:
        import cvxpy as cp
        n, m = B.shape
        dim_theta = n if generators is not None else np.asarray(Htheta).shape[1]
        self.theta = cp.Parameter(dim_theta, name="theta")
        Y = cp.Variable((N + 1, n), name="y")
        V = cp.Variable((N, m), name="v")
        Lq, Lr, Lp = psd_factor("Q", Q), psd_factor("R", R), psd_factor("P", P)
        cost = (cp.sum_squares(Y[:N] @ Lq.T) + cp.sum_squares(V @ Lr.T)
                + cp.sum_squares(Lp @ Y[N]))
        cons = [Y[1:] == Y[:N] @ A.T + V @ B.T,
                V @ Gu.T + Y[:N] @ Gx.T <= np.broadcast_to(gbar, (N, gbar.size)),
                F @ Y[N] <= f]
        if generators is not None:
            c, G = generators
            xi = cp.Variable(G.shape[1], name="xi")
            cons += [self.theta - Y[0] == c + G @ xi, xi <= 1, xi >= -1]
        else:
            cons.append(np.asarray(Hy) @ Y[0] <= np.asarray(h0) - np.asarray(Htheta)
                        @ self.theta)
        self.prob = cp.Problem(cp.Minimize(cost), cons)
        if not self.prob.is_dpp():  # pragma: no cover - structure fixed above
            raise SolverError("internal: the tube MPC problem is not DPP")
        self.Y, self.V = Y, V
        self.kwargs: dict[str, Any] = (
            {"solver": cp.CLARABEL, "warm_start": True} if solver == "clarabel" else
            {"solver": cp.OSQP, "warm_start": True, "eps_abs": eps, "eps_rel": eps,
             "max_iter": 100000, "polishing": False})

    def solve(self, theta: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        import cvxpy as cp
        self.theta.value = theta
        try:
            self.prob.solve(**self.kwargs)
        except cp.error.SolverError as exc:
            raise SolverError(f"tube MPC: solver failed: {exc}") from None
        st = self.prob.status
        if st in (cp.INFEASIBLE, cp.INFEASIBLE_INACCURATE):
            raise InfeasibleError("tube MPC: the nominal problem (5.46) is infeasible: the "
                                  "state lies outside the region of attraction")
        if st not in (cp.OPTIMAL, cp.OPTIMAL_INACCURATE):
            raise SolverError(f"tube MPC: solver status {st!r}")
        return np.asarray(self.Y.value, float), np.asarray(self.V.value, float)


def _nominal_terminal(AL: np.ndarray, rows: np.ndarray, gbar: np.ndarray,
                      terminal_set: Polytope | None, tol: Tolerance,
                      options: dict | None) -> Polytope:
    """Y_f: positively invariant for y+ = A_L y inside {y : rows y <= ḡ} (given or maximal)."""
    Xbar = Polytope.from_hrep(rows, gbar, tolerance=tol)
    if terminal_set is None:
        return default_terminal_set(AL, Xbar, None, tol, **(options or {}))
    if not isinstance(terminal_set, Polytope) or terminal_set.dim != AL.shape[0]:
        raise InvalidInputError(f"terminal_set must be a Polytope in R^{AL.shape[0]}")
    F, f = halfspaces(terminal_set, tol)
    h = hrep_support(F, f, rows, tol)
    if np.any(h > gbar + _margin(gbar, tol)):
        raise InvalidInputError("terminal_set is not inside the tightened constraints")
    if np.any(hrep_support(F, f, F @ AL, tol) > f + _margin(f, tol)):
        raise InvalidInputError("terminal_set is not positively invariant for the nominal "
                                "closed loop")
    return terminal_set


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
    W : Polytope or Zonotope
        Disturbance set in R^n.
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
        self.W = disturbance_set("W", W, n)
        self.AK = self.A + self.B @ self.K
        require_schur("A_K = A + B K", self.AK, t)
        self.omega = mixed_constraints(Omega, n, m, t)
        self.Omega = Omega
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
        elif given and not _zonotope_tube_certified(self.AK, Z, self.W, t):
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


def _zonotope_tube_certified(AK: np.ndarray, Z: Zonotope, W: SetLike,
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


def _as_polytope(name: str, S: Any) -> Polytope:
    """A Polytope argument of the MRIA tube, converting a Zonotope exactly (its facets)."""
    if isinstance(S, Zonotope):
        try:
            return S.to_polytope()
        except InvalidInputError as exc:
            raise InvalidInputError(f"{name}: the MRIA tube works on polytopes and this "
                                    f"zonotope has too many facets ({exc})") from None
    if not isinstance(S, Polytope):
        raise InvalidInputError(f"{name} must be a Polytope or a Zonotope; got "
                                f"{type(S).__name__}")
    return S


class MRIATubeMPC:
    """MRIA-based tube MPC of 5.4, (5.41)–(5.47), on z = (x, w(k−1)).

    Parameters
    ----------
    A : (n, n) array_like
        State matrix of x(k+1) = A x + B u + C w(k) (5.12).
    B : (n, m) array_like
        Input matrix.
    C : (n, p) array_like
        Disturbance input matrix, full column rank.
    L : (m, n) array_like
        Feedback on the deviation, u = L x + M w(k−1) (5.18); A_L = A + B L Schur.
    M : (m, p) array_like
        Feedforward of the measured w(k−1).
    W : Polytope or Zonotope in R^p
        Disturbance set, w(k) ∈ W (a Zonotope is converted to its facets: the MRIA
        iteration of chapter 5 is polytopic).
    V : Polytope or Zonotope in R^l
        Innovation set of w(k) = F w(k−1) + G v(k−1), v ∈ V.
    Omega : Polytope in R^{m+n}
        The (u, x) constraints, u first.
    N : int
        Horizon.
    F : (p, p) array_like, optional
        Disturbance model (default identity: a rate bound).
    G : (p, l) array_like, optional
        Disturbance model (default identity).
    Q, R, P : array_like, optional
        Nominal cost weights (P default: Riccati solution).
    Gamma : Polytope in R^{n+p}, optional
        The tube; default ``rs.mria(A_L, C, W, V, F=F, G=G, BM=B M, **mria_options)``.
        Checked for robust invariance of the lifted closed loop (5.21): one LP per facet,
        accepted within ``tol.lp_residual``.  Note that ``rs.mria`` iterates from {0}
        and returns an iterate within its Hausdorff ``tol`` (default 1e-6) of Γ*, so the
        tube property x ∈ y ⊕ Γ holds up to that amount; pass an RPI superset for an
        exact guarantee.
    terminal_set : Polytope in R^n, optional
        Nominal terminal set (default: maximal PI set of y+ = A_L y in the tightened set).
    w_prev0 : (p,), optional
        w(−1) for the first call (default 0).
    on_violation : {"raise", "ignore"}
        Raise DisturbanceOutOfBoundsError when a measured w(k−1) leaves W (or the
        residual is not in the range of C) by more than ``disturbance_tol``.
    disturbance_tol : float
        Accepted excess of a measured w(k−1) over W.
    mria_options : dict, optional
        Keyword arguments of ``rs.mria`` for the default Γ.
    solver : {"clarabel", "osqp"}
        QP solver behind cvxpy.
    eps : float
        Absolute and relative tolerance of OSQP.
    tolerance : Tolerance, optional
        Tolerance policy.
    terminal_options : dict, optional
        Keyword arguments of ``rs.max_rpi`` for the default terminal set.
    tol : Tolerance, optional
        Deprecated spelling of ``tolerance``.

    Notes
    -----
    ``u = ctrl(x)`` measures w(k−1) from the previous state and input, solves (5.46)
    with (x − y_0, w(k−1)) ∈ Γ* and returns u = v_0* + L (x − y_0*) + M w(k−1) (5.47).
    """

    def __init__(self, A: Any, B: Any, C: Any, L: Any, M: Any, W: SetLike, V: SetLike,
                 Omega: Polytope, N: int, F: Any = None, G: Any = None, Q: Any = None,
                 R: Any = None, *, P: Any = None, Gamma: Polytope | None = None,
                 terminal_set: Polytope | None = None, w_prev0: Any = None,
                 on_violation: str = "raise", disturbance_tol: float = 1e-6,
                 mria_options: dict | None = None, solver: str = "clarabel",
                 eps: float = 1e-7, tolerance: Tolerance | None = None,
                 terminal_options: dict | None = None, tol: Tolerance | None = None):
        self.tolerance = t = resolve(tolerance_argument("MRIATubeMPC", tolerance, tol=tol))
        self.A, self.B, self.L = system_matrices(A, B, L)
        n, m = self.B.shape
        self.n, self.m = n, m
        self.C = as_matrix("C", C, rows=n)
        p = self.C.shape[1]
        self.p = p
        if np.linalg.matrix_rank(self.C) < p:
            raise InvalidInputError("C must have full column rank (Remark 5.2.1: w(k−1) is "
                                    "recovered from consecutive states)")
        self.M = as_matrix("M", M, rows=m, cols=p)
        W, V = _as_polytope("W", W), _as_polytope("V", V)
        if W.dim != p:
            raise DimensionMismatchError(f"W must be a Polytope of dimension p = {p}")
        self.W, self.V = W, V
        self.F = np.eye(p) if F is None else as_square("F", F, p)
        self.G = np.eye(p, V.dim) if G is None else as_matrix("G", G, rows=p, cols=V.dim)
        if G is None and V.dim != p:
            raise DimensionMismatchError(f"G is needed: V has dimension {V.dim}, W has {p}")
        if isinstance(N, bool) or not isinstance(N, (int, np.integer)) or N < 1:
            raise InvalidInputError(f"N must be a positive integer; got {N!r}")
        self.N = int(N)
        check_choice("solver", solver, _TUBE_SOLVERS)
        check_choice("on_violation", on_violation, ("raise", "ignore"))
        self.on_violation = on_violation
        self.disturbance_tol = float(disturbance_tol)
        self.AL = self.A + self.B @ self.L
        require_schur("A_L = A + B L", self.AL, t)
        self.omega = mixed_constraints(Omega, n, m, t)
        self.Omega = Omega
        if Gamma is None:
            from robustsets import mria

            options = dict(mria_options or {})
            options.pop("return_diagnostics", None)
            Gamma = mria(self.AL, self.C, W, V, F=self.F, G=self.G, BM=self.B @ self.M,
                         return_diagnostics=False, **options)
        if not isinstance(Gamma, Polytope) or Gamma.dim != n + p:
            raise InvalidInputError(f"Gamma must be a Polytope in R^{n + p} (x, w_prev)")
        self.Gamma = Gamma
        self._check_gamma()
        rows_e = np.hstack([self.omega.Gu @ self.L + self.omega.Gx, self.omega.Gu @ self.M])
        self.gbar = self.omega.g - np.asarray(Gamma.support(rows_e), dtype=float)
        if np.any(self.gbar < -t.feasibility):
            raise InfeasibleError("the constraints tightened by Γ* are empty: the MRIA tube "
                                  "is too large for Ω")
        GL = self.omega.Gu @ self.L + self.omega.Gx
        self.terminal_set = _nominal_terminal(self.AL, GL, self.gbar, terminal_set, t,
                                              terminal_options)
        self.Q, self.R, self.P = check_weights(Q, R, P, self.A, self.B, t)
        Hg, hg = halfspaces(Gamma, t)
        Hx, Hw = Hg[:, :n], Hg[:, n:]
        Ff, ff = halfspaces(self.terminal_set, t)
        self._nominal = _NominalProblem(self.A, self.B, self.omega.Gu, self.omega.Gx,
                                        self.gbar, Ff, ff, self.N, self.Q, self.R, self.P,
                                        -Hx, np.hstack([Hx, Hw]), hg, solver, eps)
        self._Hw, self._hw = halfspaces(W, t)
        self._Cpinv = np.linalg.pinv(self.C)
        self.w_prev0 = np.zeros(p) if w_prev0 is None else as_vector("w_prev0", w_prev0,
                                                                     size=p)
        self.last_nominal: tuple[np.ndarray, np.ndarray] | None = None
        self.last_w_prev: np.ndarray | None = None
        self._prev: tuple[np.ndarray, np.ndarray] | None = None

    @property
    def tol(self) -> Tolerance:
        """Deprecated alias of :attr:`tolerance` (the tolerance policy)."""
        warnings.warn("MRIATubeMPC.tol is deprecated; use .tolerance", DeprecationWarning,
                      stacklevel=2)
        return self.tolerance

    def _check_gamma(self) -> None:
        """R(Γ) ⊆ Γ for the lifted loop (5.21): max over {z ∈ Γ, w ∈ (F z_w + G V) ∩ W} of
        each facet's a·(Ã z + B̃ w) is at most its bound (one LP per facet)."""
        n, p, t = self.n, self.p, self.tolerance
        Hg, hg = halfspaces(self.Gamma, t)
        Hv, hv = halfspaces(self.V, t)
        Hw, hw = halfspaces(self.W, t)
        l = self.V.dim
        # variables (z (n+p), w (p), v (l))
        nz = n + p
        rows = [np.hstack([Hg, np.zeros((Hg.shape[0], p + l))]),
                np.hstack([np.zeros((Hw.shape[0], nz)), Hw, np.zeros((Hw.shape[0], l))]),
                np.hstack([np.zeros((Hv.shape[0], nz + p)), Hv])]
        Aeq = np.hstack([np.zeros((p, n)), self.F, -np.eye(p), self.G])
        lp = LinearProgram(np.vstack(rows), np.r_[hg, hw, hv], Aeq, np.zeros(p), tolerance=t)
        At = np.block([[self.AL, self.B @ self.M], [np.zeros((p, n)), np.zeros((p, p))]])
        Bt = np.vstack([self.C, np.eye(p)])
        for a, b in zip(Hg, hg, strict=True):
            c = np.r_[a @ At, a @ Bt, np.zeros(l)]
            res = lp.maximize(c)
            # LP optima are accurate to the solver's feasibility tolerance: accept lp_residual
            if res.status != "optimal" or res.value > b + t.lp_residual * max(1.0, abs(b)):
                raise InvalidInputError("Gamma is not robust invariant for the lifted closed "
                                        "loop (5.21): R(Γ) ⊄ Γ")

    def reset(self, x0: Any, w_prev: Any = None) -> tuple[np.ndarray, np.ndarray]:
        """Start at x0 with w(−1) = w_prev (default ``w_prev0``); solve (5.46).

        Parameters
        ----------
        x0 : (n,) array_like
            Initial state.
        w_prev : (p,) array_like, optional
            w(−1).

        Returns
        -------
        tuple of numpy.ndarray
            Nominal states (N+1, n) and inputs (N, m).
        """
        xv = as_vector("x0", x0, size=self.n)
        w = self.w_prev0 if w_prev is None else as_vector("w_prev", w_prev, size=self.p)
        self._prev = None
        self.last_w_prev = w.copy()
        return self._solve(xv, w)

    def _solve(self, x: np.ndarray, w: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        Y, V = self._nominal.solve(np.r_[x, w])
        self.last_nominal = (Y, V)
        return Y, V

    def measure_w_prev(self, x: np.ndarray) -> np.ndarray:
        """w(k−1) = C⁺ (x(k) − A x(k−1) − B u(k−1)) (Remark 5.2.1), checked against W.

        Parameters
        ----------
        x : (n,) array
            The measured state x(k).

        Returns
        -------
        numpy.ndarray
            (p,) w(k−1) (``w_prev0`` before the first step).

        Raises
        ------
        DisturbanceOutOfBoundsError
            With ``on_violation="raise"``, when w(k−1) leaves W or C's range.
        """
        if self._prev is None:
            return self.w_prev0 if self.last_w_prev is None else self.last_w_prev
        xp, up = self._prev
        r = x - self.A @ xp - self.B @ up
        w = self._Cpinv @ r
        if self.on_violation == "raise":
            off_range = float(np.max(np.abs(self.C @ w - r), initial=0.0))
            excess = max(float(np.max(self._Hw @ w - self._hw)), off_range)
            if excess > self.disturbance_tol:
                raise DisturbanceOutOfBoundsError(
                    f"the measured disturbance w(k−1) = {w} leaves W (or C's range) by "
                    f"{excess:.3e}")
        return w

    def __call__(self, x: Any) -> np.ndarray:
        """(5.47): u = v_0* + L (x − y_0*) + M w(k−1).

        Parameters
        ----------
        x : (n,) array_like
            The measured state.

        Returns
        -------
        numpy.ndarray
            (m,) input.
        """
        xv = as_vector("x", x, size=self.n)
        w = self.measure_w_prev(xv)
        Y, V = self._solve(xv, w)
        u = V[0] + self.L @ (xv - Y[0]) + self.M @ w
        self.last_w_prev = w
        self._prev = (xv.copy(), u.copy())
        return u
