"""Offline constraint data shared by the robust controllers of chapters 4 and 5.

Everything here runs once, at a controller's construction (on the system data and set
helpers of :mod:`controllers.robust.system_data`): the mixed constraint set Ω of (4.2)
as normalised inequality rows, the tightening of (4.6) by support functions (4.52), the
check of a terminal set against (4.9)–(4.10), the default terminal set (maximal RPI set,
4.4) and the backward recursion that gives the region of attraction of Thm 4.2.2 as a
Polytope.

Notation (u first, as in (4.2))::

    Ω = {(u, x) : G_u u + G_x x <= g}

and with the feedback u = K x + c the same rows read ``(G_u K + G_x) x + G_u c <= g``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from robustsets import Polytope
from robustsets.errors import (
    DimensionMismatchError,
    EmptySetError,
    InfeasibleError,
    InvalidInputError,
    UnboundedSetError,
)
from robustsets.tolerance import Tolerance
from robustsets.validation import check_dims

from .system_data import (
    SetLike,
    disturbance_set,
    halfspaces,
    hrep_is_empty,
    hrep_support,
    linear_image,
    matrix_powers,
    require_schur,
    system_matrices,
)

__all__ = [
    "MixedConstraints",
    "system_matrices",
    "require_schur",
    "mixed_constraints",
    "halfspaces",
    "tightening_offsets",
    "check_terminal_set",
    "default_terminal_set",
    "backward_region",
    "matrix_powers",
    "disturbance_set",
    "linear_image",
    "hrep_support",
    "hrep_is_empty",
    "SetLike",
]


@dataclass(frozen=True)
class MixedConstraints:
    """The rows of Ω = {(u, x) : G_u u + G_x x <= g}, unit norm in (u, x).

    Attributes
    ----------
    Gu : (r, m) array
    Gx : (r, n) array
    g : (r,) array
    """

    Gu: np.ndarray
    Gx: np.ndarray
    g: np.ndarray

    @property
    def rows(self) -> int:
        """Number of rows r."""
        return int(self.g.shape[0])

    def closed_loop(self, K: np.ndarray) -> np.ndarray:
        """``G_u K + G_x``: the rows acting on x when u = K x + c.

        Parameters
        ----------
        K : (m, n) array
            Feedback gain.

        Returns
        -------
        numpy.ndarray
            (r, n) rows.
        """
        return self.Gu @ K + self.Gx

    def as_polytope(self, tolerance: Tolerance) -> Polytope:
        """Ω itself, as a Polytope in (u, x).

        Parameters
        ----------
        tolerance : Tolerance
            Tolerance policy of the Polytope.

        Returns
        -------
        Polytope
            ``{(u, x) : G_u u + G_x x <= g}``.
        """
        return Polytope.from_hrep(np.hstack([self.Gu, self.Gx]), self.g, tolerance=tolerance)


def mixed_constraints(Omega: Any, n: int, m: int, tolerance: Tolerance,
                      name: str = "Omega") -> MixedConstraints:
    """Validate Ω, a Polytope in R^{m+n} (u first), and return its normalised rows.

    Parameters
    ----------
    Omega : Polytope
        The mixed constraint set of (4.2).
    n : int
        State dimension.
    m : int
        Input dimension.
    tolerance : Tolerance
        Policy for the row normalisation.
    name : str
        Argument name for the messages.

    Returns
    -------
    MixedConstraints
        The unit rows (G_u, G_x, g).

    Raises
    ------
    InvalidInputError
        Ω is not a Polytope or has no constraints.
    DimensionMismatchError
        Ω is not in R^{m+n}.
    EmptySetError
        Ω is trivially empty.

    Notes
    -----
    Equalities are kept as pairs of inequalities.  O(r (m + n)) when H-data is stored,
    else one vertex-to-facet conversion.
    """
    if not isinstance(Omega, Polytope):
        raise InvalidInputError(f"{name} must be a Polytope in the (u, x) space of (4.2); "
                                f"got {type(Omega).__name__}")
    if Omega.dim != m + n:
        raise DimensionMismatchError(
            f"{name} must have dimension m + n = {m} + {n} = {m + n} (u first, then x); "
            f"got dimension {Omega.dim}")
    try:
        H, h = halfspaces(Omega, tolerance)
    except EmptySetError:
        raise EmptySetError(f"{name} is empty") from None
    if H.shape[0] == 0:
        raise InvalidInputError(f"{name} has no constraints (it is the whole space)")
    return MixedConstraints(H[:, :m].copy(), H[:, m:].copy(), h.copy())


def tightening_offsets(rows: np.ndarray, AK: np.ndarray, W: SetLike, count: int) -> np.ndarray:
    """Cumulative support-function tightening of (4.6)/(4.52).

    Parameters
    ----------
    rows : (r, n) array
        Rows a_r acting on the state.
    AK : (n, n) array
        Closed-loop matrix A_K.
    W : Polytope or Zonotope
        Disturbance set.
    count : int
        Number of tightening steps N.

    Returns
    -------
    numpy.ndarray
        (count + 1, r) cumulative offsets, ``off[0] = 0``.

    Raises
    ------
    UnboundedSetError
        W has an infinite support value in a constraint direction.

    Notes
    -----
    For rows ``a_r`` acting on the state (here ``G_u K + G_x``), returns ``off`` of shape
    (count + 1, r) with

        off[i, r] = Σ_{j=0}^{i-1} h_{A_K^j W}(a_r) = Σ_{j<i} h_W((A_K^j)ᵀ a_r),

    so that Ω_i = {(u, x) : G_u u + G_x x <= g − off[i]} is exactly
    Ω ⊖ [K; I] W ⊖ ... ⊖ [K; I] A_K^{i−1} W (the Pontryagin difference of a polyhedron by
    a set only shifts each of its rows by the set's support function).  Cost: count
    batched support evaluations of W: closed form for a Zonotope (O(r n p) each), one
    matrix product on stored vertices, or one LP per row for an H-polytope.
    """
    r, n = rows.shape
    off = np.zeros((count + 1, r))
    D = rows.copy()
    for j in range(count):
        h = np.asarray(W.support(D), dtype=float).reshape(r) if r else np.zeros(0)
        if np.any(~np.isfinite(h)):
            raise UnboundedSetError("W must be bounded (a polytope): its support function is "
                                    "infinite in a constraint direction")
        off[j + 1] = off[j] + h
        D = D @ AK  # rows of a (A_K^{j+1}) = ((A_K^{j+1})ᵀ a)ᵀ
    return off


def _margin(b: np.ndarray, tolerance: Tolerance) -> np.ndarray:
    return tolerance.feasibility * np.maximum(1.0, np.abs(b))


def check_terminal_set(Xf: Polytope, AK: np.ndarray, W_N: SetLike, rows: np.ndarray,
                       bound: np.ndarray, tolerance: Tolerance,
                       name: str = "terminal_set") -> None:
    """Raise InvalidInputError unless X_f satisfies (4.9) and (4.10).

    Parameters
    ----------
    Xf : Polytope
        Candidate terminal set.
    AK : (n, n) array
        Closed-loop matrix.
    W_N : Polytope or Zonotope
        A_K^N W.
    rows : (r, n) array
        Closed-loop constraint rows G_u K + G_x.
    bound : (r,) array
        Bounds of Ω_N.
    tolerance : Tolerance
        Acceptance threshold (relative feasibility).
    name : str
        Argument name for the messages.

    Raises
    ------
    InvalidInputError
        X_f is not a Polytope, is empty, or violates (4.9) or (4.10).

    Notes
    -----
    (4.10): ``[K; I] X_f ⊆ Ω_N``, i.e. ``h_{X_f}(a_r) <= b_N,r`` for the closed-loop rows.
    (4.9):  ``A_K X_f ⊕ A_K^N W ⊆ X_f``, i.e. for each row (f_j, φ_j) of X_f,
    ``h_{X_f}(A_Kᵀ f_j) + h_{A_K^N W}(f_j) <= φ_j``.
    Both within ``tolerance.feasibility · max(1, |b|)``.  Cost: one LP on the
    inequalities of X_f per row of Ω and per row of X_f, and one batched support
    evaluation of W_N; no vertex enumeration.
    """
    if not isinstance(Xf, Polytope):
        raise InvalidInputError(f"{name} must be a Polytope; got {type(Xf).__name__}")
    check_dims(name, (name, Xf.dim), ("A", AK.shape[0]))
    F, f = halfspaces(Xf, tolerance)
    if hrep_is_empty(F, f, tolerance):
        raise InvalidInputError(f"{name} is empty")
    h = hrep_support(F, f, rows, tolerance)
    bad = h > bound + _margin(bound, tolerance)
    if np.any(bad):
        r = int(np.argmax(h - bound))
        raise InvalidInputError(
            f"{name} violates (4.10) [K; I] X_f ⊆ Ω_N: constraint row {r} reaches "
            f"{h[r]:.6g} > {bound[r]:.6g}")
    lhs = hrep_support(F, f, F @ AK, tolerance) + np.asarray(W_N.support(F), dtype=float)
    if np.any(lhs > f + _margin(f, tolerance)):
        j = int(np.argmax(lhs - f))
        raise InvalidInputError(
            f"{name} violates (4.9) A_K X_f ⊕ A_K^N W ⊆ X_f: row {j} reaches "
            f"{lhs[j]:.6g} > {f[j]:.6g}")


def default_terminal_set(AK: np.ndarray, X_N: Polytope, W_N: SetLike | None,
                         tolerance: Tolerance, **kwargs: Any) -> Polytope:
    """Maximal RPI set of x+ = A_K x + w, w ∈ W_N, inside X_N (``rs.max_rpi``), as in 4.4.

    Parameters
    ----------
    AK : (n, n) array
        Closed-loop matrix.
    X_N : Polytope
        The constraint set {x : (K x, x) ∈ Ω_N}.
    W_N : Polytope or Zonotope or None
        Disturbance set of the terminal dynamics; None for the nominal system.
    tolerance : Tolerance
        Policy of the emptiness LP.
    **kwargs
        Passed to ``robustsets.max_rpi`` (``return_diagnostics`` is ignored).

    Returns
    -------
    Polytope
        X_f (an H-polytope).

    Raises
    ------
    InfeasibleError
        The maximal RPI set is empty.

    Notes
    -----
    ``rs.max_rpi`` needs only support functions of W_N and LPs on the growing row set
    (Gilbert–Tan / Kolmanovsky–Gilbert); emptiness of the result is one more LP.
    """
    from robustsets import max_rpi

    kwargs.pop("return_diagnostics", None)
    Xf = max_rpi(AK, X_N, W=W_N, **kwargs)
    if not isinstance(Xf, Polytope):
        raise InvalidInputError(f"expected a Polytope from max_rpi; got {type(Xf).__name__}")
    try:
        F, f = halfspaces(Xf, tolerance)
        empty = hrep_is_empty(F, f, tolerance)
    except EmptySetError:
        empty = True
    if empty:
        raise InfeasibleError("the maximal RPI terminal set is empty: the disturbance is too "
                              "large for the tightened constraints Ω_N")
    return Xf


def backward_region(Xf: Polytope, stage_rows_x: np.ndarray, stage_rows_v: np.ndarray,
                    stage_bounds: np.ndarray, Ax: np.ndarray, Bv: np.ndarray,
                    tolerance: Tolerance) -> list[Polytope]:
    """Backward recursion of the feasible sets of a horizon-N linear constraint system.

    Parameters
    ----------
    Xf : Polytope
        Terminal set R_N.
    stage_rows_x : (r, n) array
        S_x.
    stage_rows_v : (r, m) array
        S_v.
    stage_bounds : (N, r) array
        s_i per stage.
    Ax : (n, n) array
        Dynamics in x.
    Bv : (n, m) array
        Dynamics in v.
    tolerance : Tolerance
        Tolerance policy of the lifted polytopes.

    Returns
    -------
    list of Polytope
        ``[R_0, ..., R_N]``.

    Notes
    -----
    With the stage constraints ``S_x x + S_v v <= s_i`` (i = 0..N−1) and dynamics
    x+ = Ax x + Bv v, the set of states from which the remaining horizon is feasible is

        R_N = X_f,   R_i = proj_x {(x, v) : S_x x + S_v v <= s_i,  Ax x + Bv v ∈ R_{i+1}},

    so ``R_0 = {x : C(x) feasible}`` (Thm 4.2.2), the projection onto x of the lifted
    polyhedron in (x, v_0, ..., v_{N−1}), computed as N projections from R^{n+m} to R^n
    instead of one from R^{n+Nm}.  Projection (Fourier–Motzkin or vertex based) is
    exponential in n: this is for low-dimensional plants or offline analysis only; the
    controllers never call it at construction.
    """
    n = Ax.shape[0]
    N = stage_bounds.shape[0]
    sets: list[Polytope] = [Xf]
    R = Xf
    for i in range(N - 1, -1, -1):
        if R.is_empty:
            sets.append(Polytope.empty(n))
            continue
        F, f = halfspaces(R, tolerance)
        A_lift = np.vstack([np.hstack([stage_rows_x, stage_rows_v]),
                            np.hstack([F @ Ax, F @ Bv])])
        b_lift = np.r_[stage_bounds[i], f]
        lifted = Polytope.from_hrep(A_lift, b_lift, tolerance=tolerance)
        R = lifted.project(range(n)) if not lifted.is_empty else Polytope.empty(n)
        sets.append(R)
    return sets[::-1]


@dataclass(frozen=True)
class TightenedDesign:
    """Offline data of (4.5)–(4.10) shared by the chapter-4 controller and robust MPC.

    Attributes
    ----------
    A : numpy.ndarray
        State matrix.
    B : numpy.ndarray
        Input matrix.
    K : numpy.ndarray
        Feedback gain (u = K x).
    AK : numpy.ndarray
        A_K = A + B K.
    W : Polytope or Zonotope
        Disturbance set.
    W_N : Polytope or Zonotope
        A_K^N W.
    omega : MixedConstraints
        Rows of Ω.
    GK : numpy.ndarray
        G_u K + G_x.
    offsets : numpy.ndarray
        (N+1, r) support-function tightening (4.52).
    bounds : numpy.ndarray
        g − offsets, so that Ω_i = {G_u u + G_x x <= bounds[i]}.
    X_N : Polytope
        {x : (K x, x) ∈ Ω_N} (4.54).
    terminal_set : Polytope
        X_f with (4.9)–(4.10).
    AK_powers : numpy.ndarray
        (N+1, n, n) powers of A_K.
    spectral_radius : float
        ρ(A_K).
    N : int
        Horizon.
    """

    A: np.ndarray
    B: np.ndarray
    K: np.ndarray
    AK: np.ndarray
    W: SetLike
    W_N: SetLike
    omega: MixedConstraints
    GK: np.ndarray
    offsets: np.ndarray
    bounds: np.ndarray
    X_N: Polytope
    terminal_set: Polytope
    AK_powers: np.ndarray
    spectral_radius: float
    N: int

    @property
    def n(self) -> int:
        """State dimension."""
        return int(self.A.shape[0])

    @property
    def m(self) -> int:
        """Input dimension."""
        return int(self.B.shape[1])


def tightened_design(A: Any, B: Any, K: Any, W: Any, Omega: Any, N: Any,
                     terminal_set: Polytope | None, tolerance: Tolerance,
                     terminal_options: dict | None = None) -> TightenedDesign:
    """Validate the data of chapter 4 and compute Ω_0..Ω_N (4.6), X_N and X_f (4.7)–(4.10).

    Parameters
    ----------
    A : (n, n) array_like
        State matrix.
    B : (n, m) array_like
        Input matrix.
    K : (m, n) array_like
        Feedback gain, u = K x; A + B K Schur.
    W : Polytope or Zonotope
        Disturbance set in R^n.
    Omega : Polytope
        Mixed constraints on (u, x), u first.
    N : int
        Horizon (>= 1).
    terminal_set : Polytope or None
        X_f to check, or None for the maximal RPI set.
    tolerance : Tolerance
        Tolerance policy.
    terminal_options : dict, optional
        Keyword arguments of ``robustsets.max_rpi``.

    Returns
    -------
    TightenedDesign
        The offline data.

    Raises
    ------
    InvalidInputError, DimensionMismatchError
        Bad shapes or types.
    UnstableSystemError
        A + B K is not Schur stable.
    InfeasibleError
        Ω_N is empty (the tightening exceeds the bounds) or X_f is empty.

    Notes
    -----
    Cost: N batched support evaluations of W (closed form for a Zonotope), the image
    W_N = A_K^N W (a Zonotope for a Zonotope W), ``robustsets.max_rpi`` for the default
    X_f (LPs only) or the LP check (4.9)–(4.10) of a given one.  No vertex enumeration:
    the 12-state chain of masses is designed in seconds.
    """
    A, B, K = system_matrices(A, B, K)
    n, m = B.shape
    if isinstance(N, bool) or not isinstance(N, (int, np.integer)) or N < 1:
        raise InvalidInputError(f"N must be a positive integer; got {N!r}")
    N = int(N)
    W = disturbance_set("W", W, n)
    AK = A + B @ K
    rho = require_schur("A_K = A + B K", AK, tolerance)
    omega = mixed_constraints(Omega, n, m, tolerance)
    powers = matrix_powers(AK, N + 1)
    GK = omega.closed_loop(K)
    offsets = tightening_offsets(GK, AK, W, N)
    bounds = omega.g[None, :] - offsets
    if np.any(bounds[N] < -tolerance.feasibility):
        raise InfeasibleError(
            f"Ω_N is empty for N = {N}: the accumulated tightening Σ h_{{A_K^j W}} exceeds "
            "the constraint bounds (reduce W or N)")
    W_N = linear_image(W, powers[N])
    X_N = Polytope.from_hrep(GK, bounds[N], tolerance=tolerance)
    if terminal_set is None:
        terminal_set = default_terminal_set(AK, X_N, W_N, tolerance,
                                            **(terminal_options or {}))
    check_terminal_set(terminal_set, AK, W_N, GK, bounds[N], tolerance)
    return TightenedDesign(A, B, K, AK, W, W_N, omega, GK, offsets, bounds, X_N,
                           terminal_set, powers, rho, N)
