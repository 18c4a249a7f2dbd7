"""Monte-Carlo verification of a controller design: many closed loops, one report.

``verify(design, plant, disturbance, trials, steps, x0=..., seed=...)`` runs ``trials``
closed loops of ``steps`` steps and reports

* constraint violations of Ω (the controller's (u, x) constraint set, u first): the
  number of violating trials and (trial, step) pairs and the worst margin
  ``min_k min_j (g_j − G_j [u(k); x(k)])`` over unit rows (negative = violated);
* the time to reach a target set (default: the controller's terminal set X_f), per
  trial, as the first step k with x(k) in the target;
* for failing trials, the full disturbance sequence and initial state
  (:class:`Failure`), which :func:`replay` runs again through the controller's own
  online law (``controllers.robust.simulate``).

Trials are split into batches of ``batch_size``; batch b draws its initial states and
disturbances from ``SeedSequence(seed, spawn_key=(b,))`` — the b-th child of
``SeedSequence(seed).spawn`` — so the result is a function of (seed, trials,
batch_size) only, not of the backend, the number of workers or the order of execution.

The optimization-free controller (chapter 4) is simulated as array arithmetic: its
online law is ``u(k) = K x(k) + c_k`` with the corrections c of the reset LP shifted
forward (c_k = 0 for k >= N, see ``controllers.robust.optimization_free``), so a batch
of T trials costs a few (·, n) × (n, T) products per step.  Any other controller (a
callable with ``reset``) runs trial by trial through ``controllers.robust.simulate``.

The report records (:class:`VerificationReport`, :class:`Failure`) and their file
(:func:`load_report`) are defined in ``controllers/verification/_report.py`` and
re-exported here.
"""

from __future__ import annotations

import copy
import time
from dataclasses import dataclass
from typing import Any

import numpy as np

from robustsets import Polytope, Zonotope
from robustsets.errors import (
    DimensionMismatchError,
    InfeasibleError,
    InvalidInputError,
)
from robustsets.invariance._progress import ProgressBar
from robustsets.tolerance import Tolerance, resolve
from robustsets.validation import as_matrix, as_points, as_square, tolerance_argument

from ..robust.constraints import halfspaces
from ..robust.disturbances import Disturbance, FromArray, sample_uniform
from ..robust.simulation import LinearPlant, SimulationResult, simulate
from ._report import REPORT_FORMAT as REPORT_FORMAT
from ._report import Failure, VerificationReport, load_report

__all__ = ["verify", "VerificationReport", "Failure", "replay", "load_report",
           "batch_seeds", "BACKENDS"]

BACKENDS = ("local", "dask")


# ----------------------------------------------------------------------------- batches
def batch_seeds(seed: int, batches: int) -> list[np.random.SeedSequence]:
    """Per-batch seed sequences: the children of ``SeedSequence(seed).spawn(batches)``.

    Parameters
    ----------
    seed : int
        Master seed of the run.
    batches : int
        Number of batches.

    Returns
    -------
    list of numpy.random.SeedSequence
        ``SeedSequence(seed, spawn_key=(b,))`` for ``b = 0 .. batches-1``: batch b's
        sequence does not depend on the number of batches.
    """
    return [np.random.SeedSequence(seed, spawn_key=(b,)) for b in range(batches)]


def _fresh(P: Polytope) -> Polytope:
    """A copy without cached solver objects (HiGHS models do not pickle)."""
    A, b, Aeq, beq = P.hrep(minimal=not P.has_hrep)
    return Polytope.from_hrep(A, b, Aeq=Aeq, beq=beq) if not P.has_vrep else \
        Polytope.from_vrep(P.vertices)


def _portable(gen: Disturbance) -> Disturbance:
    g = copy.copy(gen)
    for k, v in vars(g).items():
        if isinstance(v, Polytope):
            setattr(g, k, _fresh(v))
        elif isinstance(v, Zonotope):
            setattr(g, k, Zonotope(v.center, v.generators))
    return g


@dataclass
class _Batch:
    """The plain-array data of one batch (what a worker needs; picklable)."""

    index: int
    start: int
    size: int
    seed: np.random.SeedSequence
    X0: np.ndarray            # (T, n) or (1, n) for a common x0
    C: np.ndarray             # (T, N, m) or (1, N, m): corrections of the plans


@dataclass
class _System:
    """Controller law u = K x + c_k, plant x+ = A x + B u + E w, rows of Ω and target."""

    K: np.ndarray
    A: np.ndarray
    B: np.ndarray
    E: np.ndarray
    Hu: np.ndarray
    Hx: np.ndarray
    h: np.ndarray
    hmarg: np.ndarray
    T_H: np.ndarray | None
    T_h: np.ndarray | None
    disturbance: Any          # a Disturbance, or a (trials, steps, p) array
    steps: int
    max_failures: int


def _run_batch(sys_: _System, bt: _Batch, record: bool = False
               ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray | None]:
    """Simulate one batch in the (n, T) layout.

    Returns the per-trial worst margin, number of violating steps, first violating step
    (−1 if none), first step in the target (−1 if never) and, with ``record``, the
    (T, steps, p) disturbances.
    """
    s = sys_
    T, steps = bt.size, s.steps
    n = s.A.shape[0]
    X = np.ascontiguousarray(np.broadcast_to(bt.X0, (T, n)).T)          # (n, T)
    shared = bt.C.shape[0] == 1
    Ct = bt.C[0] if shared else np.ascontiguousarray(np.moveaxis(bt.C, 0, -1))
    N = bt.C.shape[1]
    gen: Disturbance | None = None
    Wseq = None
    if isinstance(s.disturbance, Disturbance):
        gen = copy.deepcopy(s.disturbance)      # batches may run concurrently
        gen.reset(T, np.random.SeedSequence(bt.seed.entropy,
                                            spawn_key=(*bt.seed.spawn_key, 1)))
    else:
        Wseq = s.disturbance[bt.start: bt.start + T]
    worst = np.full(T, np.inf)
    nviol = np.zeros(T, dtype=np.int64)
    first = np.full(T, -1, dtype=np.int64)
    reach = np.full(T, -1, dtype=np.int64)
    rec = np.empty((T, steps, s.E.shape[1])) if record else None
    hcol, mcol = s.h[:, None], s.hmarg[:, None]
    ein = np.einsum

    def check_target(k: int) -> None:
        # only the trials that have not reached the target yet (the first entry counts)
        if s.T_H is None:
            return
        todo = np.flatnonzero(reach < 0)
        if todo.size == 0:
            return
        inside = np.all(s.T_H @ X[:, todo] <= np.asarray(s.T_h)[:, None], axis=0)
        reach[todo[inside]] = k

    for k in range(steps):
        check_target(k)
        U = ein("mn,nt->mt", s.K, X)
        if k < N:
            U = U + (Ct[k][:, None] if shared else Ct[k])
        Z = ein("ru,ut->rt", s.Hu, U) + ein("rn,nt->rt", s.Hx, X) - hcol     # −margin
        np.minimum(worst, -Z.max(axis=0), out=worst)
        bad = (Z > mcol).any(axis=0)
        nviol += bad
        first[bad & (first < 0)] = k
        w = gen(k, X.T) if gen is not None else np.asarray(Wseq)[:, k, :]
        if rec is not None:
            rec[:, k] = w
        X = ein("ij,jt->it", s.A, X) + ein("im,mt->it", s.B, U) + ein("ip,tp->it", s.E, w)
    check_target(steps)
    return worst, nviol, first, reach, rec


def _run_batch_task(sys_: _System, bt: _Batch) -> tuple[dict[str, np.ndarray], list[Failure]]:
    """Run a batch; on violations run it again with recording to save the sequences."""
    worst, nviol, first, reach, _ = _run_batch(sys_, bt)
    failures: list[Failure] = []
    bad = np.flatnonzero(nviol)
    if bad.size and sys_.max_failures > 0:
        _, _, _, _, rec = _run_batch(sys_, bt, record=True)
        assert rec is not None
        for i in bad[np.argsort(worst[bad])][: sys_.max_failures]:
            x0 = bt.X0[0] if bt.X0.shape[0] == 1 else bt.X0[i]
            failures.append(Failure(bt.start + int(i), bt.index, int(i), int(first[i]),
                                    float(worst[i]), np.array(x0), rec[i].copy()))
    return {"worst": worst, "nviol": nviol, "reach": reach}, failures


# ----------------------------------------------------------------------------- entry point
def _plant_matrices(design: Any, plant: Any, E: Any) -> tuple[np.ndarray, ...] | None:
    n, m = design.n, design.m
    if plant is None:
        A, B = design.A, design.B
        Em = np.eye(n) if E is None else as_matrix("E", E, rows=n)
        return A, B, Em
    if isinstance(plant, tuple) and len(plant) in (2, 3):
        plant = LinearPlant(*plant)
    if isinstance(plant, LinearPlant):
        if plant.n != n or plant.m != m:
            raise DimensionMismatchError(
                f"verify: plant has n = {plant.n}, m = {plant.m} but the design has "
                f"n = {n}, m = {m}")
        if E is not None:
            raise InvalidInputError("verify: give E either in the plant or as E=, not both")
        return as_square("plant.A", plant.A, n), plant.B, plant.E
    return None


def _initial_states(x0: Any, n: int, count: int, rng: np.random.Generator) -> np.ndarray:
    if isinstance(x0, Polytope):
        return sample_uniform(x0, count, rng)
    X0, single = as_points("x0", x0, n)
    return X0


def verify(design: Any, plant: Any = None, disturbance: Any = None, trials: int = 1000,
           steps: int = 100, *, x0: Any = None, seed: int = 0, batch_size: int = 10000,
           backend: str = "local", scheduler: Any = None, target: Any = "default",
           E: Any = None, max_failures: int = 10, tolerance: Tolerance | None = None,
           progress: bool = False, tol: Tolerance | None = None) -> VerificationReport:
    """Run ``trials`` closed loops of ``design`` on ``plant`` and report on them.

    Parameters
    ----------
    design
        The controller: an :class:`~controllers.robust.OptimizationFreeController`
        (vectorised batches), or any controller with ``Omega`` and ``reset`` that
        ``controllers.robust.simulate`` can run (trial by trial, local backend only).
    plant
        ``None`` (the design's own model x+ = A x + B u + E w), a
        :class:`~controllers.robust.LinearPlant` or a tuple ``(A, B[, E])`` (model
        mismatch), or a callable ``plant(x, u, w)`` (trial by trial).
    disturbance
        A generator of :mod:`controllers.robust.disturbances` (reset per batch with the
        batch's seed), or an array (trials, steps, p) of given sequences.
    trials, steps : int
    x0
        Initial state(s): (n,) common to all trials, (trials, n) one per trial, or a
        Polytope to sample uniformly (one reset LP per trial).
    seed : int
        Master seed; batch b uses ``SeedSequence(seed, spawn_key=(b,))``.
    batch_size : int
        Trials per batch (part of the experiment: same seed and batch size, same result
        on every backend).
    backend : {"local", "dask"}
        ``"dask"`` runs the batches on a ``dask.distributed`` cluster (see
        ``scheduler``).
    scheduler : distributed.Client, str or None
        For ``backend="dask"``: a ``distributed.Client``, a scheduler address, or
        ``None`` for a LocalCluster of 2 single-threaded workers started (and closed)
        here.  Ignored by the local backend.
    target
        Polytope for the time-to-target statistics; ``"default"`` the design's
        ``terminal_set`` when it has one; ``None`` none.
    E : (n, p), optional
        Disturbance input matrix when ``plant`` is None (default identity).
    max_failures : int
        Failing trials kept (with their disturbance sequences) per batch and overall.
    tolerance : Tolerance, optional
        A constraint row counts as violated when its excess exceeds
        ``tolerance.feasibility · max(1, |g_j|)`` (as ``simulate_batch``).
    progress : bool, default False
        Draw a progress bar on stderr: per batch on the vectorised path (local or dask,
        counted as batches finish), per trial on the trial-by-trial path.
    tol : Tolerance, optional
        Deprecated spelling of ``tolerance``.

    Returns
    -------
    VerificationReport

    Notes
    -----
    Cost (vectorised path): ``steps`` × O((r + n) (n + m) T) flops per batch of T, plus
    one LP per distinct initial state; a batch with failures is simulated twice (the
    second time recording its disturbances).  Memory O(batch_size · (n + r)).
    """
    t_start = time.perf_counter()
    if backend not in BACKENDS:
        raise InvalidInputError(f"verify: backend must be one of {BACKENDS}; got {backend!r}")
    for name, v, lo in (("trials", trials, 1), ("steps", steps, 0),
                        ("batch_size", batch_size, 1), ("max_failures", max_failures, 0)):
        if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < lo:
            raise InvalidInputError(f"verify: {name} must be an integer >= {lo}; got {v!r}")
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise InvalidInputError(f"verify: seed must be a non-negative integer; got {seed!r}")
    trials, steps, batch_size = int(trials), int(steps), int(batch_size)
    if x0 is None:
        raise InvalidInputError("verify: give x0 (a state, one per trial, or a Polytope)")
    if disturbance is None:
        raise InvalidInputError("verify: give a disturbance (a generator or an array)")
    if not isinstance(disturbance, Disturbance):
        arr = np.asarray(disturbance, dtype=float)
        if arr.ndim != 3 or arr.shape[0] != trials or arr.shape[1] < steps:
            raise InvalidInputError(f"verify: disturbance array must have shape (trials, "
                                    f">= steps, p) = ({trials}, {steps}, p); got {arr.shape}")
        if not np.all(np.isfinite(arr)):
            raise InvalidInputError("verify: disturbance contains NaN or inf")
        disturbance = arr
    t = resolve(tolerance_argument("verify", tolerance, tol=tol))
    if target == "default":
        target = getattr(design, "terminal_set", None)
    if target is not None and not isinstance(target, Polytope):
        raise InvalidInputError(f"verify: target must be a Polytope or None; got "
                                f"{type(target).__name__}")
    from ..robust.optimization_free import OptimizationFreeController
    mats = _plant_matrices(design, plant, E) if isinstance(
        design, OptimizationFreeController) else None
    nb = -(-trials // batch_size)
    seeds = batch_seeds(int(seed), nb)
    if mats is None:
        if backend != "local":
            raise InvalidInputError("verify: backend='dask' needs the vectorised path (an "
                                    "OptimizationFreeController on a linear plant)")
        with ProgressBar(trials, progress, "verify (trials)") as bar:
            rep = _verify_loop(design, plant, disturbance, trials, steps, x0, seeds,
                               batch_size, target, E, max_failures, t, bar)
        rep.seed = int(seed)
        rep.seconds = time.perf_counter() - t_start
        return rep
    A, B, Em = mats
    n = design.n
    if target is not None and target.dim != n:
        raise DimensionMismatchError(f"verify: target has dimension {target.dim}, the state "
                                     f"{n}")
    p = Em.shape[1]
    if isinstance(disturbance, Disturbance):
        if getattr(disturbance, "dim", p) != p:
            raise DimensionMismatchError(f"verify: the disturbance has {disturbance.dim} "
                                         f"components but E has {p} columns")
    elif disturbance.shape[2] != p:
        raise DimensionMismatchError(f"verify: the disturbance has {disturbance.shape[2]} "
                                     f"components but E has {p} columns")
    H, h = halfspaces(design.Omega, t)
    m = design.m
    TH = Th = None
    if target is not None:
        TH, Th = halfspaces(target, t)
        Th = Th + t.feasibility * np.maximum(1.0, np.abs(Th))
    sys_ = _System(design.K, A, B, Em, H[:, :m], H[:, m:], h,
                   t.feasibility * np.maximum(1.0, np.abs(h)), TH, Th,
                   _portable(disturbance) if isinstance(disturbance, Disturbance)
                   else disturbance, steps, max_failures)
    batches = _make_batches(design, x0, trials, batch_size, seeds)
    with ProgressBar(len(batches), progress, "verify (batches)") as bar:
        if backend == "local":
            outs = []
            for i, bt in enumerate(batches):
                outs.append(_run_batch_task(sys_, bt))
                bar.update(i + 1)
        else:
            outs = _run_dask(sys_, batches, scheduler, bar)
    rep = _assemble(outs, trials, steps, int(seed), batch_size, backend, target is not None,
                    max_failures)
    rep.seconds = time.perf_counter() - t_start
    return rep


def _make_batches(design: Any, x0: Any, trials: int, batch_size: int,
                  seeds: list[np.random.SeedSequence]) -> list[_Batch]:
    n = design.n
    common = None
    if not isinstance(x0, Polytope):
        X0, single = as_points("x0", x0, n)
        if single:
            common = (X0, design.solve_plan(X0[0]).c[None])
        elif X0.shape[0] != trials:
            raise DimensionMismatchError(f"verify: {X0.shape[0]} initial states for "
                                         f"{trials} trials")
    out = []
    for b, ss in enumerate(seeds):
        start = b * batch_size
        size = min(batch_size, trials - start)
        if common is not None:
            X, C = common
        else:
            if isinstance(x0, Polytope):
                rng = np.random.default_rng(np.random.SeedSequence(
                    ss.entropy, spawn_key=(*ss.spawn_key, 0)))
                X = sample_uniform(x0, size, rng)
            else:
                X = as_points("x0", x0, n)[0][start:start + size]
            try:
                C = np.stack([design.solve_plan(x).c for x in X])
            except InfeasibleError as exc:
                raise InfeasibleError(f"verify: an initial state of batch {b} lies outside "
                                      f"the region of attraction ({exc})") from None
        out.append(_Batch(b, start, size, ss, np.asarray(X, float), np.asarray(C, float)))
    return out


def _assemble(outs: list[tuple[dict[str, np.ndarray], list[Failure]]], trials: int,
              steps: int, seed: int, batch_size: int, backend: str, has_target: bool,
              max_failures: int) -> VerificationReport:
    worst = np.concatenate([o[0]["worst"] for o in outs])
    nviol = np.concatenate([o[0]["nviol"] for o in outs])
    reach = np.concatenate([o[0]["reach"] for o in outs])
    fails = sorted((f for o in outs for f in o[1]), key=lambda f: (f.margin, f.trial))
    return VerificationReport(trials, steps, seed, batch_size, backend, worst, nviol, reach,
                              fails[:max_failures], 0.0, has_target)


def _run_dask(sys_: _System, batches: list[_Batch], scheduler: Any, bar: ProgressBar
              ) -> list[tuple[dict[str, np.ndarray], list[Failure]]]:
    try:
        from distributed import Client, LocalCluster, as_completed
    except ImportError:
        raise InvalidInputError("verify: backend='dask' needs dask.distributed; install "
                                "the extra: pip install 'robustsets[dask]'") from None
    own_cluster = None
    if scheduler is None:
        own_cluster = LocalCluster(n_workers=2, threads_per_worker=1, processes=False,
                                   dashboard_address=None)
        client = Client(own_cluster)
    elif isinstance(scheduler, Client):
        client = scheduler
    elif isinstance(scheduler, str):
        client = Client(scheduler)
    else:
        raise InvalidInputError(f"verify: scheduler must be a distributed.Client, an "
                                f"address or None; got {type(scheduler).__name__}")
    try:
        [sys_future] = client.scatter([sys_], broadcast=True, hash=False)
        futures = [client.submit(_run_batch_task, sys_future, bt, pure=False)
                   for bt in batches]
        for done, _ in enumerate(as_completed(futures), start=1):
            bar.update(done)
        return client.gather(futures)
    finally:
        if own_cluster is not None:
            client.close()
            own_cluster.close()
        elif isinstance(scheduler, str):
            client.close()


# ----------------------------------------------------------------------------- per trial
def _verify_loop(design: Any, plant: Any, disturbance: Any, trials: int, steps: int, x0: Any,
                 seeds: list[np.random.SeedSequence], batch_size: int, target: Any, E: Any,
                 max_failures: int, t: Tolerance, bar: ProgressBar) -> VerificationReport:
    """Trial-by-trial verification through ``simulate`` (any controller)."""
    Omega = getattr(design, "Omega", None)
    if not isinstance(Omega, Polytope):
        raise InvalidInputError("verify: the design must expose its constraint set Omega "
                                "(a Polytope in (u, x), u first)")
    if not callable(design):
        raise InvalidInputError("verify: design must be a controller u = design(x)")
    if plant is None:
        A, B = getattr(design, "A", None), getattr(design, "B", None)
        if A is None or B is None:
            raise InvalidInputError("verify: give a plant (the design has no model A, B)")
        plant = LinearPlant(A, B, E)
    H, h = halfspaces(Omega, t)
    hmarg = t.feasibility * np.maximum(1.0, np.abs(h))
    worst = np.full(trials, np.inf)
    nviol = np.zeros(trials, dtype=np.int64)
    reach = np.full(trials, -1, dtype=np.int64)
    fails: list[Failure] = []
    TH = Th = None
    if target is not None:
        TH, Th = halfspaces(target, t)
        Th = Th + t.feasibility * np.maximum(1.0, np.abs(Th))
    for b, ss in enumerate(seeds):
        start = b * batch_size
        size = min(batch_size, trials - start)
        if isinstance(x0, Polytope):
            rng = np.random.default_rng(np.random.SeedSequence(
                ss.entropy, spawn_key=(*ss.spawn_key, 0)))
            X0 = sample_uniform(x0, size, rng)
        else:
            pts, single = as_points("x0", x0, int(np.shape(x0)[-1]))
            X0 = np.repeat(pts, size, axis=0) if single else pts[start:start + size]
        trial_seeds = np.random.SeedSequence(ss.entropy, spawn_key=(*ss.spawn_key, 1)
                                             ).spawn(size)
        for i in range(size):
            g = (disturbance if isinstance(disturbance, Disturbance)
                 else FromArray(disturbance[start + i]))
            res = simulate(design, plant, X0[i], steps, g, seed=trial_seeds[i])
            j = start + i
            if res.margins is not None and res.margins.size:
                worst[j] = float(res.margins.min())
                bad = np.any(res.margins < -hmarg[None, :], axis=1)
                nviol[j] = int(bad.sum())
                if bad.any() and len(fails) < max_failures:
                    fails.append(Failure(j, b, i, int(np.argmax(bad)), worst[j], X0[i].copy(),
                                         res.w.copy()))
            if TH is not None:
                inside = np.all(res.x @ TH.T <= np.asarray(Th)[None, :], axis=1)
                if inside.any():
                    reach[j] = int(np.argmax(inside))
            bar.update(j + 1, f"{int(np.count_nonzero(nviol[:j + 1]))} failing")
    fails.sort(key=lambda f: (f.margin, f.trial))
    return VerificationReport(trials, steps, 0, batch_size, "local", worst, nviol, reach,
                              fails, 0.0, target is not None)


def replay(failure: Failure, design: Any, plant: Any = None, *, E: Any = None
           ) -> SimulationResult:
    """Run a saved failing trial again through the controller's own online law.

    ``controllers.robust.simulate(design, plant, failure.x0, steps, FromArray(failure.w))``
    with ``plant`` defaulting to the design's model ``LinearPlant(A, B, E)``.  The
    controller's ``on_violation`` policy applies to disturbances outside W.

    Parameters
    ----------
    failure : Failure
        A failing trial of a :class:`VerificationReport`.
    design : controller
        The controller that was verified (with ``A`` and ``B`` when ``plant`` is None).
    plant : LinearPlant or callable, optional
        The plant of the verification run (default: the design's model).
    E : (n, p) array_like, optional
        Disturbance input matrix of the default plant.

    Returns
    -------
    SimulationResult
        The replayed closed loop (states, inputs, disturbances, margins).

    Raises
    ------
    InvalidInputError
        When ``failure`` is not a :class:`Failure`.
    """
    if not isinstance(failure, Failure):
        raise InvalidInputError(f"replay: failure must be a Failure; got "
                                f"{type(failure).__name__}")
    if plant is None:
        plant = LinearPlant(design.A, design.B, E)
    return simulate(design, plant, failure.x0, failure.w.shape[0], FromArray(failure.w))
