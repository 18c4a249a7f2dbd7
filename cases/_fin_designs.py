"""Fin stabilizer, chapters 4 and 5: the set computations and closed loops of the case.

The offline designs and runs built on the case record
:class:`cases.fin_stabilizer.FinStabilizer`: the chapter-4 design (mRPI set ``F_K``,
``X_N``, the maximal RPI terminal set ``X_f``, the optimization-free controller and its
region of attraction; :func:`chapter4_design`), the closed loops of Figs. 4.2–4.5 with
the robust MPC beside it (:func:`run_closed_loop`, :func:`chapter4_loops`), and the
chapter-5 MRIA sets in the lifted space (:func:`chapter5_mria`), with the run cache they
share (:func:`clear_cache`).

Separate from :mod:`cases.fin_stabilizer`, which holds the data and the closed-form
formulas of the text and re-exports every public name of this module (import them from
there): this module computes sets and runs controllers, the record only describes the
plant.  The record's module imports this one, so the functions that build the default
case import :class:`~cases.fin_stabilizer.FinStabilizer` when called.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

import robustsets as rs
from robustsets.errors import InvalidInputError

if TYPE_CHECKING:
    from cases.fin_stabilizer import FinStabilizer

__all__ = [
    "Chapter4Design", "ClosedLoop", "Chapter5MRIA", "chapter4_design", "chapter4_loops",
    "chapter5_mria", "run_closed_loop", "matched_M", "clear_cache", "LOOP_STEPS",
    "LOOP_STEPS_QUICK", "MRPI_EPSILON", "MPC_R", "MRIA_TOL", "MRIA_TOL_QUICK",
]


# ============================================================================ chapter 4

#: closed-loop lengths (steps of T_s = 0.1 s) of the figures: full and quick
LOOP_STEPS = 200
LOOP_STEPS_QUICK = 80
#: epsilon of the mRPI outer approximation (Raković et al. 2005), as a fraction of X_t
MRPI_EPSILON = 1e-5

_CACHE: dict[tuple, Any] = {}


def _cached(key: tuple, build: Any) -> Any:
    if key not in _CACHE:
        _CACHE[key] = build()
    return _CACHE[key]


def clear_cache() -> None:
    """Forget the cached designs, closed loops and MRIA sets of this module."""
    _CACHE.clear()





def _area(P: rs.Polytope) -> float:
    return float(P.volume())


@dataclass(frozen=True, eq=False)
class Chapter4Design:
    """The chapter-4 design of 4.4 for one case.

    Attributes
    ----------
    case : the FinStabilizer data.
    controller : the :class:`controllers.OptimizationFreeController` (before ``reset``).
    F_K : outer approximation of the mRPI set of ``x+ = A_K x + w``, ``w ∈ W`` (4.4),
        within ``epsilon`` (``rs.mrpi``).
    X_N : the set (4.54).
    X_f : the maximal RPI set of ``x+ = A_K x + w``, ``w ∈ A_K^N W``, inside ``X_N``
        (4.9)–(4.10) (``rs.max_rpi``).
    R : region of attraction of Thm 4.2.2 (``controller.region_of_attraction()``).
    X_t : target set.
    timings : seconds spent on each offline computation.
    diagnostics : the diagnostics of the mRPI computation (s, alpha, error bound).
    """

    case: FinStabilizer
    controller: Any
    F_K: rs.Polytope
    X_N: rs.Polytope
    X_f: rs.Polytope
    R: rs.Polytope
    X_t: rs.Polytope
    timings: dict[str, float]
    diagnostics: dict[str, Any]

    @property
    def sets(self) -> dict[str, rs.Polytope]:
        """The named sets ``R, X_N, X_f, X_t, F_K``."""
        return {"R": self.R, "X_N": self.X_N, "X_f": self.X_f, "X_t": self.X_t,
                "F_K": self.F_K}

    @property
    def areas(self) -> dict[str, float]:
        """Areas of the named sets (m^0: rad · rad/s)."""
        return {k: _area(P) for k, P in self.sets.items()}

    @property
    def F_K_inside_X_t(self) -> bool:
        """Condition (4.4): ``F_K ⊆ X_t``."""
        return bool(self.F_K <= self.X_t)

    @property
    def x0_in_R(self) -> bool:
        """Whether the thesis's initial state lies in the region of attraction."""
        return bool(self.R.contains(self.case.x0))

    @property
    def bounding_box_R(self) -> dict[str, list[float]]:
        """Bounding box of R as ``{"lower": [...], "upper": [...]}``."""
        lo, hi = self.R.bounding_box()
        return {"lower": list(map(float, lo)), "upper": list(map(float, hi))}

    def vertex_dict(self, keys: Any) -> dict[str, np.ndarray]:
        """Vertices of the named sets (for figure functions and JSON files).

        Parameters
        ----------
        keys : iterable of str
            Names among ``R, X_N, X_f, X_t, F_K``.

        Returns
        -------
        dict
            Name -> (k, 2) vertex array.
        """
        return {k: self.sets[k].vertices for k in keys}


def chapter4_design(case: FinStabilizer | None = None, *, quick: bool = False
                    ) -> Chapter4Design:
    """Offline design of 4.4: F_K, X_N, X_f, the controller and its region of attraction.

    Steps: ``F_K = rs.mrpi(A_K, W, epsilon)`` (4.25) and check (4.4); the controller
    ``OptimizationFreeController(A_d, B_d, K, W, Omega, N)``, whose default terminal set is
    the thesis's choice ``X_f = max_rpi(A_K, X_N, A_K^N W)`` (4.9)–(4.10) with ``X_N`` of
    (4.54); its region of attraction ``R`` (Thm 4.2.2).  Cached per case for the run (``quick`` only
    selects the cache slot; the design is the same).

    Parameters
    ----------
    case : FinStabilizer, optional
        The case (default: the dissertation's reading "b").
    quick : bool
        Selects the cache slot only.

    Returns
    -------
    Chapter4Design
        Sets, controller, timings and diagnostics.

    Notes
    -----
    Complexity: dominated by the maximal-RPI iteration and the backward projection of R
    (a few hundred LPs / small vertex enumerations for n = 2, N = 10).
    """
    from cases.fin_stabilizer import FinStabilizer

    case = FinStabilizer.from_dissertation() if case is None else case

    def build() -> Chapter4Design:
        from time import perf_counter

        from controllers import OptimizationFreeController

        t: dict[str, float] = {}
        diag: dict[str, Any] = {}
        t0 = perf_counter()
        F_K, dm = rs.mrpi(case.A_K, case.W, epsilon=MRPI_EPSILON, representation="polytope",
                          return_diagnostics=True)
        t["mrpi_s"] = perf_counter() - t0
        diag["mrpi"] = {"s": dm.s, "alpha": dm.alpha, "error_bound": dm.error_bound,
                        "iterations": dm.iterations}
        t0 = perf_counter()
        # X_f: the controller's default, the maximal RPI set of x+ = A_K x + w,
        # w in A_K^N W, inside X_N of (4.54) (rs.max_rpi), as chosen in 4.4
        ctrl = OptimizationFreeController(case.A, case.B, case.K, case.W, case.Omega, case.N)
        t["controller_s"] = perf_counter() - t0
        X_N, X_f = ctrl.X_N, ctrl.terminal_set
        t0 = perf_counter()
        R = ctrl.region_of_attraction()
        t["region_s"] = perf_counter() - t0
        return Chapter4Design(case, ctrl, F_K, X_N, X_f, R, case.X_t, t, diag)

    return _cached(("design4", case.key), build)


@dataclass(frozen=True, eq=False)
class ClosedLoop:
    """One closed-loop run from ``x0``.

    Attributes
    ----------
    name : str
        Controller name.
    x : numpy.ndarray
        (T+1, 2) states.
    u : numpy.ndarray
        (T,) fin angles ``alpha_m``.
    w : numpy.ndarray
        (T,) normalized moments.
    t_x : numpy.ndarray
        (T+1,) times of the states, s.
    t_u : numpy.ndarray
        (T,) times of the inputs, s.
    alpha_e : numpy.ndarray
        (T,) angles of attack (4.48).
    step_times : numpy.ndarray
        (T,) seconds per control call (the first call of the optimization-free controller
        follows its initial LP).
    init_s : float
        Seconds of the controller's ``reset(x0)`` (the one LP of the optimization-free
        controller; 0 when the controller has no reset).
    target : Polytope
        The target set X_t (for the entry time).
    """

    name: str
    x: np.ndarray
    u: np.ndarray
    w: np.ndarray
    t_x: np.ndarray
    t_u: np.ndarray
    alpha_e: np.ndarray
    step_times: np.ndarray
    init_s: float
    target: rs.Polytope = field(repr=False)

    @property
    def alpha_m(self) -> np.ndarray:
        """Fin angle, the input ``u = alpha_m``."""
        return self.u

    @property
    def max_alpha_e(self) -> float:
        """``max_k |alpha_e(k)|``."""
        return float(np.max(np.abs(self.alpha_e)))

    @property
    def max_alpha_m(self) -> float:
        """``max_k |alpha_m(k)|``."""
        return float(np.max(np.abs(self.u)))

    @property
    def entry_step(self) -> int | None:
        """First k from which ``x(j) ∈ X_t`` for all later j of the run (None if never)."""
        inside = np.asarray(self.target.contains(self.x), dtype=bool)
        if not inside[-1]:
            return None
        outside = np.flatnonzero(~inside)
        return 0 if outside.size == 0 else int(outside[-1] + 1)

    @property
    def entry_time(self) -> float | None:
        """``entry_step`` in seconds."""
        k = self.entry_step
        return None if k is None else float(self.t_x[k])

    @property
    def time_per_step(self) -> float:
        """Median time of the control calls (the online steps), seconds."""
        return float(np.median(self.step_times)) if self.step_times.size else 0.0


def run_closed_loop(case: FinStabilizer, control: Any, w: Any, *, x0: Any = None,
                    name: str = "controller", reset: bool = True, steps: int | None = None,
                    seed: Any = 0) -> ClosedLoop:
    """Simulate ``x(k+1) = A_d x(k) + B_d u(k) + B_w w(k)`` with ``u(k) = control(x(k))``.

    Uses :func:`controllers.robust.simulate` on the plant ``(A_d, B_d, B_w)``.
    ``control`` is any controller or callable state -> input; ``w`` a (steps, 1) array
    of moments or a disturbance generator (then ``steps`` is required).  With ``reset``
    and a controller that has ``reset``, ``reset(x0)`` is called first and timed
    separately (the optimization-free controller's one LP).  O(steps) calls.

    Parameters
    ----------
    case : FinStabilizer
        The plant data.
    control : callable
        Controller (``u = control(x)``).
    w : array_like or Disturbance
        (steps, 1) moments or a generator.
    x0 : (2,) array_like, optional
        Initial state (default the case's).
    name : str
        Name of the run.
    reset : bool
        Call (and time) ``control.reset(x0)`` first.
    steps : int, optional
        Number of steps (required with a generator).
    seed : int
        Seed of a generator.

    Returns
    -------
    ClosedLoop
        The run.

    Raises
    ------
    InvalidInputError
        A generator without ``steps``.
    """
    from time import perf_counter

    from controllers.robust import simulate

    x = case.x0.copy() if x0 is None else np.asarray(x0, dtype=float).copy()
    if isinstance(w, np.ndarray) or isinstance(w, (list, tuple)):
        w = np.asarray(w, dtype=float).reshape(-1, 1)
        steps = w.shape[0] if steps is None else int(steps)
    elif steps is None:
        raise InvalidInputError("steps is required with a disturbance generator")
    init_s = 0.0
    if reset and hasattr(control, "reset"):
        t0 = perf_counter()
        control.reset(x)
        init_s = perf_counter() - t0
    res = simulate(control, (case.A, case.B, case.Bw), x, int(steps), w, seed=seed,
                   reset=False)
    U = res.u[:, 0]
    T = U.size
    return ClosedLoop(name=name, x=res.x, u=U, w=res.w[:, 0], t_x=np.arange(T + 1) * case.Ts,
                      t_u=np.arange(T) * case.Ts, alpha_e=case.alpha_e(res.x[:-1], U),
                      step_times=res.times, init_s=init_s, target=case.X_t)


#: input weight of the robust MPC cost.  The stated R = 10 (with Q = diag(10, 2)) makes the
#: MPC's unconstrained law the LQR gain [-0.49, -0.48], whose attractor does not fit in
#: X_t (its closed loop never enters X_t); R = 0.1 gives the LQR gain [-6.10, -3.64],
#: consistent with the printed K, and reproduces "similar performance".
MPC_R = 0.1


def _robust_mpc(design: Chapter4Design, R: float = MPC_R) -> Any:
    """The robust MPC of 4.4: tightened constraints (4.52)/(4.54), the same X_f, cost
    ``sum_{i<10} R u_i^2 + x_i^T Q x_i + x_10^T S_f x_10`` with ``Q = diag(10, 2)``, input
    weight ``R`` (:data:`MPC_R`) and ``S_f`` the Riccati solution (so it shares the region
    of attraction)."""
    from controllers import RobustMPC

    case = design.case
    return RobustMPC(case.A, case.B, case.K, case.W, case.Omega, case.N,
                     Q=case.lqr_Q, R=np.array([[R]]), terminal_set=design.X_f)


def chapter4_loops(case: FinStabilizer | None = None, *, quick: bool = False,
                   disturbance: str = "sinusoid", steps: int | None = None
                   ) -> dict[str, ClosedLoop]:
    """Closed loops of Figs. 4.2–4.5 from ``x0 = [0, 0.45]``: the optimization-free
    controller (4.11)–(4.13) and the robust MPC of 4.4 under the same disturbance.

    Parameters
    ----------
    case : FinStabilizer, optional
        The case (default: the dissertation's reading "b").
    quick : bool
        Shorter runs (80 steps instead of 200).
    disturbance : str
        A kind of :meth:`FinStabilizer.disturbance_generator` (default the 7-s sinusoid
        of 4.4; both loops see the same seeded stream).
    steps : int, optional
        Number of steps (overrides ``quick``).

    Returns
    -------
    dict
        ``{"optimization-free": ClosedLoop, "robust-mpc": ClosedLoop}`` (cached).
    """
    from cases.fin_stabilizer import FinStabilizer

    case = FinStabilizer.from_dissertation() if case is None else case
    T = (LOOP_STEPS_QUICK if quick else LOOP_STEPS) if steps is None else int(steps)

    def build() -> dict[str, ClosedLoop]:
        design = chapter4_design(case, quick=quick)
        of = run_closed_loop(case, design.controller, case.disturbance_generator(disturbance),
                             steps=T, name="optimization-free")
        mpc = _cached(("mpc4", case.key), lambda: _robust_mpc(design))
        rm = run_closed_loop(case, mpc, case.disturbance_generator(disturbance), steps=T,
                             name="robust-mpc")
        return {"optimization-free": of, "robust-mpc": rm}

    return _cached(("loops4", case.key, T, disturbance), build)


# ============================================================================ chapter 5

#: Hausdorff tolerance of the MRIA iteration (full and quick)
MRIA_TOL = 1e-4
MRIA_TOL_QUICK = 1e-3


def matched_M(case: FinStabilizer) -> np.ndarray:
    """A designed ``M`` for ``u = L x + M w(k-1)`` (an improvement over the reproduction's
    ``M = 0``): the least-squares cancellation ``M = -(B^T B)^{-1} B^T B_w``, which makes
    ``B M + B_w`` small, so that only the change ``w(k) - w(k-1)`` drives the state.
    Ignores the input constraints (the chapter-5 example has none).  O(n m^2).

    Parameters
    ----------
    case : FinStabilizer
        The case.

    Returns
    -------
    numpy.ndarray
        (1, 1) gain M.
    """
    return -np.linalg.lstsq(case.B, case.Bw, rcond=None)[0]


@dataclass(frozen=True, eq=False)
class Chapter5MRIA:
    """MRIA sets of (5.53) in the lifted space ``z = (phi, p, w(k-1))`` (section 5.6).

    Attributes
    ----------
    case : the chapter-5 case (``|w| <= 1``).
    M : (1, 1) array, the ``M`` of ``u = L x + M w(k-1)`` (0 for the reproduction).
    lifted : ``{"inf": Γ, "0.1": Γ}``, the MRIA sets (3-D).
    projected : their projections onto ``x = (phi, p)``.
    diagnostics : iterations and final Hausdorff changes of each ``rs.mria`` run.
    headline : areas, volumes, the ratio of projected areas (r_w = 0.1 over r_w = inf).
    """

    case: FinStabilizer
    M: np.ndarray
    lifted: dict[str, rs.Polytope]
    projected: dict[str, rs.Polytope]
    diagnostics: dict[str, Any]
    headline: dict[str, Any]


def _rate_key(r: float | None) -> str:
    return "inf" if r is None else f"{r:g}"


def chapter5_mria(*, rate_bounds: tuple[float | None, ...] = (None, 0.1),
                  M: str = "zero", reading: str = "b", gain: str = "printed",
                  quick: bool = False, tol: float | None = None) -> Chapter5MRIA:
    """MRIA sets of section 5.6 for each rate bound, lifted and projected (Fig. 5.2).

    For each ``r_w``: ``Γ = rs.mria(A_K, B_w, W, V, BM=B_d M)`` with ``W = [-1, 1]``,
    ``V = [-r_w, r_w]`` (``[-2, 2]`` for ``r_w = inf``, i.e. w free in W), iterated from
    ``{0}`` until the Hausdorff change is below ``tol``; then ``Proj_x Γ``.  ``M="zero"``
    reproduces the thesis (see docs/data_readings.md, 'Chapter 5 example: the gain M');
    ``M="matched"`` uses :func:`matched_M`.

    Parameters
    ----------
    rate_bounds : tuple of float or None
        The r_w values (None: r_w = inf).
    M : {"zero", "matched"}
        The gain M.
    reading : {"b", "a"}
        Data reading.
    gain : {"printed", "lqr"}
        Feedback gain.
    quick : bool
        Looser Hausdorff tolerance (``MRIA_TOL_QUICK``).
    tol : float, optional
        Hausdorff stopping threshold (overrides ``quick``).

    Returns
    -------
    Chapter5MRIA
        Lifted and projected sets, diagnostics, headline numbers.

    Raises
    ------
    InvalidInputError
        Unknown M.

    Notes
    -----
    Cached.  Complexity: one LP-based projection (5.50)–(5.52) per iterate.
    """
    from cases.fin_stabilizer import FinStabilizer

    if M not in ("zero", "matched"):
        raise InvalidInputError(f"M must be 'zero' or 'matched'; got {M!r}")
    tol_ = (MRIA_TOL_QUICK if quick else MRIA_TOL) if tol is None else float(tol)

    def build() -> Chapter5MRIA:
        from time import perf_counter

        lifted: dict[str, rs.Polytope] = {}
        projected: dict[str, rs.Polytope] = {}
        diag: dict[str, Any] = {}
        base = FinStabilizer.from_dissertation(reading, gain, "ch5")
        Mv = np.zeros((1, 1)) if M == "zero" else matched_M(base)
        for r in rate_bounds:
            case = FinStabilizer.from_dissertation(reading, gain, "ch5", r)
            BM = None if M == "zero" else case.B @ Mv
            t0 = perf_counter()
            G, d = rs.mria(case.A_K, case.Bw, case.W_scalar, case.V, BM=BM, tol=tol_,
                           return_diagnostics=True)
            key = _rate_key(r)
            lifted[key] = G
            projected[key] = G.project([0, 1])
            diag[key] = {"iterations": d.iterations, "converged": d.converged,
                         "last_hausdorff": float(d.hausdorff[-1]) if len(d.hausdorff) else None,
                         "vertices": int(G.vertices.shape[0]), "time_s": perf_counter() - t0}
        keys = list(lifted)
        head: dict[str, Any] = {"M": float(Mv[0, 0]), "tol": tol_}
        for k in keys:
            head[f"area_projected_r_{k}"] = _area(projected[k])
            head[f"volume_lifted_r_{k}"] = _area(lifted[k])
        if "inf" in lifted and "0.1" in lifted:
            head["ratio_projected_area_0.1_over_inf"] = (
                head["area_projected_r_0.1"] / head["area_projected_r_inf"])
            head["ratio_lifted_volume_0.1_over_inf"] = (
                head["volume_lifted_r_0.1"] / head["volume_lifted_r_inf"])
        return Chapter5MRIA(base, Mv, lifted, projected, diag, head)

    return _cached(("mria5", rate_bounds, M, reading, gain, tol_), build)
