"""Result objects of the invariant-set routines (diagnostics).

Every routine returns its set; with ``return_diagnostics=True`` it returns
``(set, result)`` where ``result`` is one of these frozen dataclasses.  All of them carry
``converged``, ``iterations``, ``status`` and ``message`` (the scipy ``OptimizeResult``
convention); the rest is algorithm specific and listed per class.

``status`` says what happened, in one word: ``"converged"`` (the stopping rule was met and
the set is what the routine promises), ``"approximation"`` (a valid outer set whose
distance to the exact one is not certified, e.g. an order-reduced mRPI zonotope),
``"max_iter"`` (the iteration cap was reached: the set is the last iterate),
``"empty"`` (no state satisfies the constraints), ``"diverged"`` (the iterates grew
without bound), ``"fixed_point"`` / ``"steps"`` for the N-step sets (the fixed point was
reached / all N steps were taken).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..polytope import Polytope
from ..projected import ProjectedPolytope

__all__ = ["MRPIResult", "MaxRPIResult", "MRIAResult", "FixedPointResult", "NStepResult",
           "TemplateRPIResult"]


@dataclass(frozen=True)
class MRPIResult:
    """Diagnostics of :func:`~robustsets.invariance.mrpi`.

    Attributes
    ----------
    set : the returned outer approximation F (a Polytope or a Zonotope, see
        ``representation``).
    inner : an inner approximation ``F_s ⊕ {A^s c} ⊆ F_inf`` (= F_s when 0 ∈ W), of the
        same type.
    s, alpha : the pair of the stopping test ``A^s F_m ⊆ α F_m``.
    block : m, the number of steps after which ``F_m`` spans the reachable subspace
        (1 when W is full-dimensional with 0 in its interior).
    epsilon : the requested ε.
    error_bound : the certified
        ``α/(1−α) · max_{j<m} max_i h_{A^j F_s}(±e_i) <= epsilon``.
    center : ``c = (I − A)^{-1} w_c``, the image of the centring point ``w_c ∈ relint W``.
    subspace_dim : dimension of the A-invariant subspace that holds ``F_inf − c``.
    alpha_history, bound_history : α(s) and the error bound for each s tried.
    representation : ``"polytope"`` or ``"zonotope"``, the route that computed the set.
    iterations : int
        Number of iterations (steps) taken.
    converged : bool
        Whether the stopping rule was met.
    status : str
        ``"converged"`` (certified ε-approximation) or ``"approximation"``
        (order-reduced: RPI and outer, the ε-bound does not hold; ``error_bound`` is
        the certified distance to F_inf of the head-and-tail route, or inf for the
        facet-scaling route).
    message : str
        One line on what happened.
    """

    set: Any
    inner: Any
    s: int
    alpha: float
    block: int
    epsilon: float
    error_bound: float
    center: np.ndarray
    subspace_dim: int
    iterations: int
    converged: bool
    status: str
    message: str
    alpha_history: np.ndarray = field(repr=False)
    bound_history: np.ndarray = field(repr=False)
    representation: str = "polytope"


@dataclass(frozen=True)
class MaxRPIResult:
    """Diagnostics of :func:`~robustsets.invariance.max_rpi`.

    Attributes
    ----------
    set : the maximal (robust) positively invariant set O_∞ (possibly empty).
    determination_index : k*, the first k at which the rows of step k + 1 are redundant
        for O_k (so O_∞ = O_{k*}); None when not converged.
    tightening : (k* + 1, m) array, row k is ``Σ_{j<k} h_W(A^{jᵀ} a_i)``.
    rows_per_step : number of non-redundant new rows found at each step.
    finitely_determined : whether the a-priori sufficient condition holds:
        A Schur, X bounded in the observable directions and 0 ∈ int(X ⊖ F) for an outer
        mRPI approximation F (None when it was not checked).
    verified : ``A O ⊕ W ⊆ O`` and ``O ⊆ X`` checked by support functions afterwards.
    iterations : int
        Number of iterations (steps) taken.
    converged : bool
        Whether the stopping rule was met.
    status : str
        ``"converged"``, ``"empty"``, ``"max_iter"`` or ``"diverged"``.
    message : str
        One line on what happened.
    """

    set: Polytope
    determination_index: int | None
    iterations: int
    converged: bool
    status: str
    message: str
    tightening: np.ndarray = field(repr=False)
    rows_per_step: tuple[int, ...] = ()
    finitely_determined: bool | None = None
    verified: bool | None = None


@dataclass(frozen=True)
class MRIAResult:
    """Diagnostics of :func:`~robustsets.invariance.mria`.

    Attributes
    ----------
    set : the last iterate Γ_N (lifted space z = (x, w_prev)).
    history : the iterates Γ_0 = {0}, Γ_1, ..., Γ_N (when ``keep_history=True``;
        otherwise only the last one).
    hausdorff : δ_H(Γ_{k}, Γ_{k+1}) for k = 0..N−1 — exact where ``hausdorff_exact`` is
        True, else a certified lower bound that already exceeded tol (see mria).
    vertex_counts : vertices of each iterate.
    merged : the largest vertex displacement of the near-duplicate merge (0 when off).
    fixed_point_residual : δ_H(Γ_N, R(Γ_N)), measured after the loop.
    hausdorff_exact : bool array, whether each entry of ``hausdorff`` is exact.
    iterations : int
        Number of iterations (steps) taken.
    converged : bool
        Whether the stopping rule was met.
    status : str
        ``"converged"`` or ``"max_iter"``.
    message : str
        One line on what happened.
    """

    set: Polytope
    iterations: int
    converged: bool
    status: str
    message: str
    hausdorff: np.ndarray = field(repr=False)
    vertex_counts: np.ndarray = field(repr=False)
    history: tuple[Polytope, ...] = field(repr=False, default=())
    merged: float = 0.0
    fixed_point_residual: float | None = None
    hausdorff_exact: np.ndarray = field(repr=False, default_factory=lambda: np.zeros(0, bool))


@dataclass(frozen=True)
class FixedPointResult:
    """Diagnostics of :func:`~robustsets.invariance.correspondence_fixed_point`.

    Attributes
    ----------
    set : the last iterate g^N(S_0).
    hausdorff : δ_H of consecutive iterates.
    history : the iterates S_0, g(S_0), ..., g^N(S_0).
    iterations : int
        Number of iterations (steps) taken.
    converged : bool
        Whether the stopping rule was met.
    status : str
        ``"converged"`` or ``"max_iter"``.
    message : str
        One line on what happened.
    """

    set: Polytope
    iterations: int
    converged: bool
    status: str
    message: str
    hausdorff: np.ndarray = field(repr=False)
    history: tuple[Polytope, ...] = field(repr=False, default=())


@dataclass(frozen=True)
class NStepResult:
    """Diagnostics of :func:`~robustsets.invariance.n_step_controllable_set`.

    Attributes
    ----------
    set : K_N (a Polytope, or a ProjectedPolytope for ``representation="implicit"``).
    sets : (K_0, K_1, ..., K_N) (K_0 = target ∩ X, a Polytope).
    iterations : int
        Number of steps taken.
    converged : bool
        Whether K_{i+1} = K_i was reached (then K_i is the maximal controllable set).
    status : str
        ``"fixed_point"``, ``"steps"`` (N steps taken), ``"empty"`` or ``"lifted"``
        (one projection of the open-loop lifted set).
    message : str
        One line on what happened.
    """

    set: Polytope | ProjectedPolytope
    sets: tuple[Polytope | ProjectedPolytope, ...]
    iterations: int
    converged: bool
    status: str
    message: str


@dataclass(frozen=True)
class TemplateRPIResult:
    """Diagnostics of :func:`~robustsets.invariance.rpi_template`.

    Attributes
    ----------
    set : the RPI polytope ``{x : T x <= c*}``.
    template : T, (r, n), unit rows.
    offsets : c*, (r,).
    verified : ``A X ⊕ W ⊆ X`` checked by r LPs after the solve.
    iterations : int
        Number of iterations (steps) taken.
    converged : bool
        Whether the stopping rule was met.
    status : str
        ``"converged"``.
    message : str
        One line on what happened.
    """

    set: Polytope
    template: np.ndarray = field(repr=False)
    offsets: np.ndarray = field(repr=False)
    iterations: int = 1
    converged: bool = True
    status: str = "converged"
    message: str = ""
    verified: bool = True
