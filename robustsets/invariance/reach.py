"""One-step sets and N-step controllable sets of ``x+ = A x + B u + w``.

* ``Pre(S) = {x : ∃u ∈ U, A x + B u + w ∈ S for all w ∈ W}`` (robust predecessor set),
* ``Suc(S) = A S ⊕ B U ⊕ W`` (successor / one-step reach set),
* ``K_N(X, U, T)``: the states that can be steered into the target T in N steps while
  respecting ``x ∈ X``, ``u ∈ U`` for every disturbance — regions of attraction of the
  receding-horizon controllers of chapters 4 and 5.

With inputs, Pre is the projection of the lifted polyhedron in (x, u) onto x.

Representations (``representation=`` of :func:`pre_set` and
:func:`n_step_controllable_set`):

``"polytope"`` (the default)
    The explicit projection, :meth:`Polytope.project` (Fourier–Motzkin / LP / vertex,
    chosen by ``method`` / ``projection``).  Beyond two states the projected sets are
    intrinsically complex (hundreds to thousands of facets), and the projection is the
    whole cost.
``"implicit"``
    A :class:`~robustsets.projected.ProjectedPolytope`: the lifted polyhedron itself,
    never projected.  Intersections with X and predecessors stack rows, so the N-step
    set is one polyhedron in ``(x, u_0, ..., u_{N−1})`` with ``rows(T) + N·(rows(X) +
    rows(U))`` rows, built in O(N · rows · n²); its queries are LPs in ``n + N m``
    variables (support, membership, bounding box).  It is exact where the set is a
    projection of stacked rows: ``Pre(S)`` of a Polytope S (any W); ``Pre(π(L))``
    without disturbance; the open-loop lifted N-step set (any W); the closed-loop
    recursion without disturbance (the same set as the lifted one).  The closed-loop
    *robust* recursion ``X ∩ Pre(K_i)`` with W ≠ {0} is not: ``Pre(π(L)) = {x : ∃u ∀w
    ∃z ...}`` lets the later inputs z depend on w, and stacking the rows of L tightened
    by ``h_W`` gives ``∃u ∃z ∀w``, the open-loop set — a subset.  That case needs one
    explicit projection per step and is refused with ``"implicit"``.
``"auto"``
    ``"polytope"`` in at most :data:`AUTO_EXPLICIT_MAX_DIM` = 2 states (the projection
    to the plane is a shadow-vertex walk, milliseconds; the fin stabilizer's sets stay
    what they were) and where only the explicit route is exact (closed-loop robust
    recursion); ``"implicit"`` otherwise.
"""

from __future__ import annotations

from typing import Any, Literal, cast, overload

import numpy as np

from ..errors import DimensionMismatchError, InvalidInputError
from ..polytope import Polytope
from ..projected import ProjectedPolytope
from ..tolerance import Tolerance, resolve
from ..validation import as_matrix, as_square, check_choice, check_dims, tolerance_argument
from ._common import check_set
from ._progress import ProgressBar
from ._vertex_ops import hull_points
from .maximal import constraint_rows
from .results import NStepResult

__all__ = ["pre_set", "reach_set", "n_step_controllable_set", "REPRESENTATIONS",
           "AUTO_EXPLICIT_MAX_DIM"]

#: the values of ``representation=`` (module docstring)
REPRESENTATIONS = ("polytope", "implicit", "auto")
#: ``representation="auto"`` keeps the explicit Polytope up to this state dimension.
#: Measured (2-core machine, robust open-loop sets, ``bench/nstep_bench.py``): n = 2
#: (chain, N = 2-10) 4-23 ms explicit, 32-48 facets; n = 3 (triple integrator, N = 2, 5)
#: 0.13 s, 76-158 facets; n = 4 (chain, N = 2) 8-35 s, 2647 facets — against about a
#: millisecond to stack the implicit set in every case.
AUTO_EXPLICIT_MAX_DIM = 2

_CLOSED_LOOP_ROBUST = (
    "the closed-loop robust recursion with a disturbance W is not a projection of "
    "stacked rows (Pre(π(L)) = {x : ∃u ∀w ∃z ...}; stacking gives the smaller open-loop "
    "set ∃u ∃z ∀w): use representation='polytope' (one projection per step) or "
    "method='lifted' (the open-loop set, implicit)")


def _system(op: str, A: Any, B: Any, U: Any, W: Any) -> tuple[np.ndarray, np.ndarray | None,
                                                                Polytope | None]:
    A = as_square("A", A)
    n = A.shape[0]
    if (B is None) != (U is None):
        raise InvalidInputError(f"{op}: give B and U together (or neither)")
    if B is not None:
        B = as_matrix("B", B, rows=n)
        if not isinstance(U, Polytope):
            raise InvalidInputError(f"{op}: U must be a Polytope; got {type(U).__name__}")
        if U.dim != B.shape[1]:
            raise DimensionMismatchError(
                f"{op}: U has dimension {U.dim} but B has {B.shape[1]} columns")
        if U.is_empty:
            from ..errors import EmptySetError
            raise EmptySetError(f"{op}: U is empty")
    if W is not None:
        check_set(op, "W", W, n, zonotope=True)
    return A, B, W


@overload
def pre_set(S: Polytope | ProjectedPolytope, A: Any, B: Any = ..., U: Polytope | None = ...,
            W: Any = ..., *, method: str = ..., representation: Literal["polytope"] = ...,
            tolerance: Tolerance | None = ..., tol: Tolerance | None = ...) -> Polytope: ...


@overload
def pre_set(S: Polytope | ProjectedPolytope, A: Any, B: Any = ..., U: Polytope | None = ...,
            W: Any = ..., *, method: str = ..., representation: str,
            tolerance: Tolerance | None = ..., tol: Tolerance | None = ...
            ) -> Polytope | ProjectedPolytope: ...


def pre_set(S: Polytope | ProjectedPolytope, A: Any, B: Any = None,
            U: Polytope | None = None, W: Any = None, *, method: str = "auto",
            representation: str = "polytope", tolerance: Tolerance | None = None,
            tol: Tolerance | None = None) -> Polytope | ProjectedPolytope:
    """Robust one-step predecessor set ``Pre(S)``.

    ``Pre(S) = {x : ∃u ∈ U  ∀w ∈ W :  A x + B u + w ∈ S}``
    ``       = π_x {(x, u) : H_S (A x + B u) <= h_S − h_W(H_Sᵀ),  u ∈ U}``.

    For an implicit ``S = π_y{(y, z) : F y + G z <= g}`` (a ProjectedPolytope) and no
    disturbance, ``Pre(S) = π_x{(x, u, z) : F (A x + B u) + G z <= g, u ∈ U}``.

    Parameters
    ----------
    S : Polytope or ProjectedPolytope
        Target set in R^n (may be unbounded); a ProjectedPolytope only without W.
    A : (n, n) array
        State matrix.
    B : (n, m) array, optional
        Input matrix; given together with U (or both None: autonomous).
    U : Polytope, optional
        Input set in R^m.
    W : Polytope or Zonotope, optional
        Bounded disturbance set in R^n.
    method : str
        Projection method of :meth:`Polytope.project` ("auto", "fourier-motzkin", "lp",
        "vertex"); not used without inputs or with the implicit representation.
    representation : {"polytope", "implicit", "auto"}
        The explicit projection (default), the lifted polyhedron as a
        :class:`~robustsets.projected.ProjectedPolytope`, or the rule of the module
        docstring (explicit in at most two states).
    tolerance : Tolerance, optional
        Tolerance policy.
    tol : Tolerance, optional
        Deprecated spelling of ``tolerance``.

    Returns
    -------
    Polytope or ProjectedPolytope
        Pre(S).  ``"polytope"``: H-data (without inputs ``{x : A x ∈ S ⊖ W}``, a
        preimage, no projection).  ``"implicit"``: the projection onto x of the lifted
        polyhedron above, in ``(x, u)`` (``(x, u, z)`` for an implicit S; ``x`` alone
        without inputs).

    Raises
    ------
    InvalidInputError, DimensionMismatchError
        Bad or mismatched arguments (B without U, wrong shapes, unknown
        ``representation``), or an implicit S together with a disturbance W (its exact
        predecessor needs ``∀w ∃z``; pass ``S.to_polytope()``).

    Notes
    -----
    The tightening ``h_S − h_W`` is the Pontryagin difference ``S ⊖ W`` on S's rows, exact
    for any H-description of S.  Cost: one support evaluation of W per row of S, and with
    inputs one projection from R^{n+m} to R^n (``"polytope"``) or none (``"implicit"``:
    O(rows · (n + m) · n) to stack the rows).  An empty S ⊖ W gives the empty set.
    """
    t = resolve(tolerance_argument("pre_set", tolerance, tol=tol))
    check_choice("representation", representation, REPRESENTATIONS, where="pre_set")
    A, B, W = _system("pre_set", A, B, U, W)
    n = A.shape[0]
    if representation == "auto":
        representation = "polytope" if n <= AUTO_EXPLICIT_MAX_DIM else "implicit"
    if isinstance(S, ProjectedPolytope):
        check_dims("pre_set", ("A", n), ("S", S.dim))
        if W is not None:
            raise InvalidInputError(
                "pre_set: S is implicit (a ProjectedPolytope) and W is given; the robust "
                "predecessor of a projection needs ∀w ∃z, which is not a projection of "
                "stacked rows: pass S.to_polytope()")
        P = _pre_projected(S, A, B, U, t)
        if representation == "implicit":
            return P
        if P.is_empty:
            return Polytope.empty(n)
        return P.to_polytope(method=method)
    check_set("pre_set", "S", S, n, bounded=False, nonempty=False)
    if representation == "implicit":
        return _pre_lifted(S, A, B, U, W, t)
    if S.is_empty:
        return Polytope.empty(n)
    H, h = constraint_rows(S, t)
    if W is not None:
        h = h - W.support(H)
    if B is None:
        return Polytope.from_hrep(H @ A, h, tolerance=t)
    Hu, hu = constraint_rows(cast(Polytope, U), t)  # _system: B and U come together
    lifted = Polytope.from_hrep(
        np.vstack([np.hstack([H @ A, H @ B]), np.hstack([np.zeros((Hu.shape[0], n)), Hu])]),
        np.r_[h, hu], tolerance=t)
    if lifted.is_empty:
        return Polytope.empty(n)
    return lifted.project(range(n), method=method)


def _pre_lifted(S: Polytope, A: np.ndarray, B: np.ndarray | None, U: Polytope | None,
                W: Any, t: Tolerance) -> ProjectedPolytope:
    """Pre(S) of a Polytope S as the implicit projection of its (x, u) polyhedron."""
    n = A.shape[0]
    if S.is_empty:
        return ProjectedPolytope(Polytope.empty(n), range(n), tolerance=t)
    H, h = constraint_rows(S, t)
    if W is not None:
        h = h - W.support(H)
    if B is None:
        return ProjectedPolytope(Polytope.from_hrep(H @ A, h, tolerance=t), range(n),
                                 tolerance=t)
    Hu, hu = constraint_rows(cast(Polytope, U), t)
    L = Polytope.from_hrep(
        np.vstack([np.hstack([H @ A, H @ B]), np.hstack([np.zeros((Hu.shape[0], n)), Hu])]),
        np.r_[h, hu], tolerance=t)
    return ProjectedPolytope(L, range(n), tolerance=t)


def _pre_projected(S: ProjectedPolytope, A: np.ndarray, B: np.ndarray | None,
                   U: Polytope | None, t: Tolerance) -> ProjectedPolytope:
    """Pre(π(L)) without disturbance: rows of L composed with the dynamics, in (x, u, z)."""
    if B is None:
        return S.preimage(A)
    n, m = B.shape
    A_l, b_l, E_l, e_l = S.lifted.hrep(minimal=False)
    keep = np.asarray(S.keep)
    aux = np.setdiff1d(np.arange(S.lifted_dim), keep)
    F, G, Fe, Ge = A_l[:, keep], A_l[:, aux], E_l[:, keep], E_l[:, aux]
    Hu, hu = constraint_rows(cast(Polytope, U), t)
    q = aux.size
    rows = np.vstack([np.hstack([F @ A, F @ B, G]),
                      np.hstack([np.zeros((Hu.shape[0], n)), Hu, np.zeros((Hu.shape[0], q))])])
    eqs = np.hstack([Fe @ A, Fe @ B, Ge])
    L = Polytope.from_hrep(rows, np.r_[b_l, hu], Aeq=eqs, beq=e_l, tolerance=t)
    return ProjectedPolytope(L, range(n), tolerance=t)


def reach_set(S: Polytope, A: Any, B: Any = None, U: Polytope | None = None,
              W: Any = None, *, tolerance: Tolerance | None = None,
              tol: Tolerance | None = None) -> Polytope:
    """Successor set ``Suc(S) = {A x + B u + w : x ∈ S, u ∈ U, w ∈ W} = A S ⊕ B U ⊕ W``.

    Parameters
    ----------
    S : Polytope
        Bounded set in R^n.
    A : (n, n) array
        State matrix.
    B : (n, m) array, optional
        Input matrix; given together with U (or both None: autonomous).
    U : Polytope, optional
        Input set in R^m.
    W : Polytope or Zonotope, optional
        Bounded disturbance set in R^n.
    tolerance : Tolerance, optional
        Tolerance policy.
    tol : Tolerance, optional
        Deprecated spelling of ``tolerance``.

    Returns
    -------
    Polytope
        Suc(S), by its vertices.

    Raises
    ------
    InvalidInputError, DimensionMismatchError
        Bad or mismatched arguments.

    Notes
    -----
    Bounded S, U, W: images of the vertices, pairwise sums, one hull (exact; the only
    routine here that enumerates vertices, since a Minkowski sum needs them).
    Cost O(k_S k_U k_W n) plus one hull.
    """
    t = resolve(tolerance_argument("reach_set", tolerance, tol=tol))
    A, B, W = _system("reach_set", A, B, U, W)
    n = A.shape[0]
    check_set("reach_set", "S", S, n, nonempty=False)
    if S.is_empty:
        return Polytope.empty(n)
    V = S.vertices @ A.T
    if B is not None:
        check_set("reach_set", "U", U, None)
        VU = U.vertices @ B.T  # type: ignore[union-attr]
        V = hull_points((V[:, None, :] + VU[None]).reshape(-1, n), t)
    if W is not None:
        V = hull_points((V[:, None, :] + W.vertices[None]).reshape(-1, n), t)
    return Polytope.from_vrep(V, tolerance=t)


@overload
def n_step_controllable_set(A: Any, B: Any, X: Polytope, U: Polytope, target: Polytope,
                            N: int, W: Any = ..., *, method: str = ..., projection: str = ...,
                            representation: Literal["polytope"] = ...,
                            stop_early: bool = ..., tolerance: Tolerance | None = ...,
                            progress: bool = ..., return_diagnostics: Literal[False] = ...,
                            tol: Tolerance | None = ...) -> Polytope: ...


@overload
def n_step_controllable_set(A: Any, B: Any, X: Polytope, U: Polytope, target: Polytope,
                            N: int, W: Any = ..., *, method: str = ..., projection: str = ...,
                            representation: Literal["polytope"] = ...,
                            stop_early: bool = ..., tolerance: Tolerance | None = ...,
                            progress: bool = ..., return_diagnostics: Literal[True],
                            tol: Tolerance | None = ...) -> tuple[Polytope, NStepResult]: ...


@overload
def n_step_controllable_set(A: Any, B: Any, X: Polytope, U: Polytope, target: Polytope,
                            N: int, W: Any = ..., *, method: str = ..., projection: str = ...,
                            representation: str, stop_early: bool = ...,
                            tolerance: Tolerance | None = ..., progress: bool = ...,
                            return_diagnostics: Literal[False] = ...,
                            tol: Tolerance | None = ...) -> Polytope | ProjectedPolytope: ...


@overload
def n_step_controllable_set(A: Any, B: Any, X: Polytope, U: Polytope, target: Polytope,
                            N: int, W: Any = ..., *, method: str = ..., projection: str = ...,
                            representation: str, stop_early: bool = ...,
                            tolerance: Tolerance | None = ..., progress: bool = ...,
                            return_diagnostics: Literal[True], tol: Tolerance | None = ...
                            ) -> tuple[Polytope | ProjectedPolytope, NStepResult]: ...


def n_step_controllable_set(A: Any, B: Any, X: Polytope, U: Polytope, target: Polytope,
                            N: int, W: Any = None, *, method: str = "recursive",
                            projection: str = "auto", representation: str = "polytope",
                            stop_early: bool = True, tolerance: Tolerance | None = None,
                            progress: bool = False, return_diagnostics: bool = False,
                            tol: Tolerance | None = None
                            ) -> (Polytope | ProjectedPolytope
                                  | tuple[Polytope | ProjectedPolytope, NStepResult]):
    """N-step robust controllable set ``K_N``: states steerable into ``target`` in N steps.

    ``method="recursive"`` (closed loop, the inputs may react to the disturbances):
    ``K_0 = target ∩ X``, ``K_{i+1} = X ∩ Pre(K_i)``.  When ``K_{i+1} = K_i`` for some
    i < N and ``stop_early`` is set, the sequence has reached its fixed point (the maximal
    robust controllable set into ``target``) and the loop stops.

    ``method="lifted"`` (open loop, one input sequence for all disturbances): the
    projection onto x of the lifted polyhedron in ``(x, u_0, ..., u_{N−1})``,

        A^k x + Σ_{j<k} A^{k−1−j} B u_j ∈ X ⊖ F_k (k < N),   ∈ T ⊖ F_N (k = N),
        u_j ∈ U,        F_k = ⊕_{j<k} A^j W,

    with the tightening done by support functions (as in (4.52)).  Without disturbance
    both methods give the same set.  The open-loop set is a subset of the closed-loop one.

    ``representation`` says whether that projection is formed (module docstring):
    ``"polytope"`` (default) projects; ``"implicit"`` returns the lifted polyhedron as a
    :class:`~robustsets.projected.ProjectedPolytope` — for ``"lifted"`` the polyhedron
    above, for ``"recursive"`` without disturbance the nested ``K_{i+1} = X ∩ Pre(K_i)``
    in ``(x, u_0, ..., u_i)`` (the same set); the closed-loop recursion with a
    disturbance has no implicit form of this kind and is refused.

    Parameters
    ----------
    A : (n, n) array
        State matrix.
    B : (n, m) array
        Input matrix.
    X : Polytope
        State constraints in R^n.
    U : Polytope
        Input constraints in R^m.
    target : Polytope
        Target set in R^n.
    N : int
        Number of steps, N >= 0.
    W : Polytope or Zonotope, optional
        Bounded disturbance set (support function only).
    method : {"recursive", "lifted"}
        Closed-loop recursion or open-loop lifted projection (above).
    projection : str
        Method passed to :meth:`Polytope.project`.
    representation : {"polytope", "implicit", "auto"}
        Explicit projection (default), the implicit lifted set, or the rule of the
        module docstring (explicit in at most two states and for the closed-loop robust
        recursion, implicit otherwise).
    stop_early : bool
        Stop the recursion at a fixed point ``K_{i+1} = K_i`` (explicit sets only: the
        equality of two projections is not decided by LPs on their rows, so the
        implicit recursion always takes N steps, stopping only when a set is empty).
    tolerance : Tolerance, optional
        Tolerance policy.
    tol : Tolerance, optional
        Deprecated spelling of ``tolerance``.
    progress : bool
        Draw a progress bar on stderr.
    return_diagnostics : bool
        Also return the :class:`~robustsets.invariance.NStepResult`.

    Returns
    -------
    Polytope or ProjectedPolytope or tuple
        K_N, or ``(K_N, NStepResult)`` with all K_i (``"lifted"``: K_0 and K_N).

    Raises
    ------
    InvalidInputError
        N < 0, unknown method or representation, B or U missing, or
        ``representation="implicit"`` with ``method="recursive"`` and a disturbance.

    Notes
    -----
    No vertex enumeration besides what the projection needs: the tightening is by
    support functions, intersections are row concatenations, emptiness and the
    fixed-point test ``K_{i+1} = K_i`` are LPs.  Cost: N projections from R^{n+m}
    (recursive) or one from R^{n+Nm} (lifted).  The sets themselves are complex beyond
    a few states, whatever the method: for the chain of two masses (n = 4, LQR terminal
    set of 72 rows, box W of 0.01) one step already has 900 facets (measured on the
    2-core machine: projection ``"vertex"`` 2.7 s, ``"auto"`` 8.8 s, Fourier–Motzkin
    134 s; N = 2: recursive 180 s, lifted 35 s).

    The implicit representation skips the projection: the lifted set has
    ``n + N m`` variables and ``rows(T) + N (rows(X) + rows(U))`` rows, built in
    O(N · rows · n²) plus one emptiness LP (per step for the recursion); a support
    value or a membership test is then one LP in that space (chain of masses,
    ``bench/nstep_bench.py``: n = 8, N = 10 built in milliseconds, queries a few ms
    each).  Use :meth:`ProjectedPolytope.to_polytope` for the explicit set when it is
    small enough.
    """
    t = resolve(tolerance_argument("n_step_controllable_set", tolerance, tol=tol))
    A, Bm, W = _system("n_step_controllable_set", A, B, U, W)
    if Bm is None:
        raise InvalidInputError("n_step_controllable_set: B and U are required")
    n = A.shape[0]
    for name, S in (("X", X), ("target", target)):
        check_set("n_step_controllable_set", name, S, n, bounded=False, nonempty=False)
    N = int(N)
    if N < 0:
        raise InvalidInputError(f"n_step_controllable_set: N must be >= 0; got {N}")
    if method not in ("recursive", "lifted"):
        raise InvalidInputError(
            f"n_step_controllable_set: method must be 'recursive' or 'lifted'; got {method!r}")
    check_choice("representation", representation, REPRESENTATIONS,
                 where="n_step_controllable_set")
    closed_loop_robust = method == "recursive" and W is not None
    if representation == "auto":
        representation = ("polytope" if n <= AUTO_EXPLICIT_MAX_DIM or closed_loop_robust
                          else "implicit")
    if representation == "implicit" and closed_loop_robust:
        raise InvalidInputError(f"n_step_controllable_set: {_CLOSED_LOOP_ROBUST}")
    implicit = representation == "implicit"
    K0 = target & X
    if implicit and N == 0:
        K0i = ProjectedPolytope(K0, range(n), tolerance=t)
        res = NStepResult(K0i, (K0i,), 0, False, "steps", "0 steps (implicit)")
        return (K0i, res) if return_diagnostics else K0i
    if method == "lifted":
        KN: Polytope | ProjectedPolytope = K0
        if N:
            L = _lifted_rows(A, Bm, X, U, target, N, W, t)
            if implicit:
                KN = ProjectedPolytope(L, range(n), tolerance=t)
            else:
                KN = Polytope.empty(n) if L.is_empty else L.project(range(n),
                                                                    method=projection)
        res = NStepResult(KN, (K0, KN) if N else (K0,), N, True, "lifted",
                          "lifted " + ("polyhedron (implicit)" if implicit else "projection"))
        return (KN, res) if return_diagnostics else KN
    sets: list[Polytope | ProjectedPolytope] = [K0]
    converged = False
    with ProgressBar(max(N, 1), progress, "n_step") as bar:
        for i in range(N):
            if implicit:
                Ki: Polytope | ProjectedPolytope = _pre_step_implicit(
                    sets[-1], A, Bm, U, X, t)
            else:
                Ki = X & pre_set(cast(Polytope, sets[-1]), A, Bm, U, W, method=projection,
                                 tolerance=t)
            sets.append(Ki)
            bar.update(i + 1)
            if Ki.is_empty:
                break
            if stop_early and not implicit and cast(Polytope, Ki).equals(
                    cast(Polytope, sets[-2])):
                converged = True
                break
    KN = sets[-1]
    msg = (f"fixed point K_{len(sets) - 2} = K_{len(sets) - 1} reached" if converged
           else f"{len(sets) - 1} steps" + (" (implicit)" if implicit else ""))
    status = ("fixed_point" if converged else "empty" if KN.is_empty else "steps")
    res = NStepResult(KN, tuple(sets), len(sets) - 1, converged, status, msg)
    return (KN, res) if return_diagnostics else KN


def _pre_step_implicit(K: Polytope | ProjectedPolytope, A: np.ndarray, B: np.ndarray,
                       U: Polytope, X: Polytope, t: Tolerance) -> ProjectedPolytope:
    """``X ∩ Pre(K)`` without disturbance, implicit (rows stacked, no projection)."""
    if isinstance(K, ProjectedPolytope):
        P = _pre_projected(K, A, B, U, t)
    else:
        P = _pre_lifted(K, A, B, U, None, t)
    return P & X


def _lifted_rows(A: np.ndarray, B: np.ndarray, X: Polytope, U: Polytope, T: Polytope,
                 N: int, W: Any, t: Tolerance) -> Polytope:
    """The open-loop lifted polyhedron in ``(x, u_0, ..., u_{N−1})`` (docstring above)."""
    n, m = B.shape
    Hx, hx = constraint_rows(X, t)
    Ht, ht = constraint_rows(T, t)
    Hu, hu = constraint_rows(U, t)
    nv = n + N * m
    rows, rhs = [], []
    Pk = np.eye(n)
    # G_k = [A^k, A^{k-1}B, ..., B, 0...]
    Gu = np.zeros((n, N * m))
    tight_x = np.zeros(Hx.shape[0])
    tight_t = np.zeros(Ht.shape[0])
    PW = np.eye(n)  # A^j for the tightening
    for k in range(N + 1):
        H, h, tight = (Hx, hx, tight_x) if k < N else (Ht, ht, tight_t)
        rows.append(H @ np.hstack([Pk, Gu]))
        rhs.append(h - tight)
        if k == N:
            break
        # advance: x_{k+1} = A x_k + B u_k
        Pk = A @ Pk
        Gu = A @ Gu
        Gu[:, k * m:(k + 1) * m] = B
        if W is not None:
            tight_x = tight_x + W.support(Hx @ PW)
            tight_t = tight_t + W.support(Ht @ PW)
            PW = A @ PW
    for j in range(N):
        blk = np.zeros((Hu.shape[0], nv))
        blk[:, n + j * m: n + (j + 1) * m] = Hu
        rows.append(blk)
        rhs.append(hu)
    return Polytope.from_hrep(np.vstack(rows), np.concatenate(rhs), tolerance=t)


