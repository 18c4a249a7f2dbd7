"""Disturbance generators for closed-loop simulation and batch verification.

Every generator produces w(k) in its own disturbance space R^p (the plant maps it into
the state by ``E``, e.g. ``E = B_w`` for the fin stabilizer) and works for one run or a
batch of T runs at once:

    gen.reset(trials=None, seed=None)   # None: one run; T: a batch
    w = gen(k, x)                       # x (n,) -> w (p,);  x (T, n) -> w (T, p)

The state is passed so that feedback generators (:class:`Adversarial`) can react to
it; the others ignore it.  Generators with memory (rate-bounded, filtered, held
bang-bang) keep one state per trial.  All sampled values lie in W (up to rounding).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from robustsets import Polytope, Zonotope
from robustsets.conversion import affine_hull
from robustsets.errors import DimensionMismatchError, InvalidInputError
from robustsets.tolerance import DEFAULT
from robustsets.validation import as_matrix, as_vector

__all__ = [
    "Disturbance", "Sinusoid", "UniformInW", "BangBang", "RateBounded", "Filtered",
    "Adversarial", "FromArray", "Zero", "sample_uniform",
]


def _polytope(name: str, W: Any) -> Polytope | Zonotope:
    """Validate a disturbance set: a non-empty bounded Polytope, or a Zonotope."""
    if isinstance(W, Zonotope):
        return W
    if not isinstance(W, Polytope):
        raise InvalidInputError(f"{name} must be a Polytope or a Zonotope; got "
                                f"{type(W).__name__} (sampling draws vertices, simplices "
                                "or generator signs, which a support function does not give; "
                                "sample a user set yourself and pass the array)")
    if W.is_empty or not W.is_bounded:
        raise InvalidInputError(f"{name} must be a non-empty polytope")
    return W


def _random_extreme_points(W: Polytope | Zonotope, count: int,
                           rng: np.random.Generator) -> np.ndarray:
    """``count`` random extreme points of W, shape (count, p).

    A Polytope: vertices drawn uniformly.  A Zonotope: corners ``c + G s`` with random
    signs s ∈ {−1, 1}^q (each corner lies in W; every vertex is such a corner), O(count p q)
    without enumerating the 2^q corners.
    """
    if isinstance(W, Zonotope):
        S = rng.choice(np.array([-1.0, 1.0]), size=(count, W.num_generators))
        return W.center[None, :] + S @ W.generators.T
    V = W.vertices
    return V[rng.integers(0, V.shape[0], size=count)]


def _check_parallelotope(W: Zonotope) -> None:
    """Raise unless W has as many generators as its affine dimension (O(n p²), one SVD)."""
    if W.num_generators != W.affine_dim:
        raise InvalidInputError(
            "sample_uniform: uniform sampling is implemented for parallelotope zonotopes "
            f"only (this one has {W.num_generators} generators in affine dimension "
            f"{W.affine_dim})")


def _uniform_parallelotope(W: Zonotope, count: int, rng: np.random.Generator
                           ) -> np.ndarray:
    """``c + G ξ`` with ξ uniform in the cube: uniform in a parallelotope W."""
    xi = rng.uniform(-1.0, 1.0, size=(count, W.num_generators))
    return W.center[None, :] + xi @ W.generators.T


def sample_uniform(W: Polytope | Zonotope, count: int, rng: np.random.Generator
                   ) -> np.ndarray:
    """``count`` points uniformly distributed in W, shape (count, p).

    Parameters
    ----------
    W : Polytope or Zonotope
        The set.  A Zonotope must be a parallelotope (as many independent generators as
        its affine dimension; boxes are): then ``c + G ξ`` with ξ uniform in the cube is
        uniform in W.
    count : int
        Number of points.
    rng : numpy.random.Generator
        Random stream.

    Returns
    -------
    numpy.ndarray
        (count, p) samples.

    Raises
    ------
    InvalidInputError
        A zonotope with more generators than its affine dimension (the image of the
        uniform cube is not uniform there).

    Notes
    -----
    A Polytope (also lower-dimensional): the vertices are triangulated (Delaunay) in W's
    affine hull, a simplex is drawn with probability proportional to its volume and a
    point inside it with Dirichlet(1, ..., 1) barycentric weights.  O(count p) after the
    triangulation (exponential in p: low dimension only).  A parallelotope: O(count p q).
    """
    if isinstance(W, Zonotope):
        _check_parallelotope(W)
        return _uniform_parallelotope(W, count, rng)
    if not isinstance(W, Polytope):
        _polytope("W", W)        # raises the InvalidInputError naming the representation
    V = W.vertices
    origin, basis, _ = affine_hull(V, W.tolerance)
    r = basis.shape[1]
    if r == 0:
        return np.repeat(origin[None, :], count, axis=0)
    Y = (V - origin) @ basis
    if r == 1:
        lo, hi = float(Y.min()), float(Y.max())
        y = rng.uniform(lo, hi, size=(count, 1))
        return origin + y @ basis.T
    from scipy.spatial import Delaunay
    tri = Delaunay(Y)
    S = Y[tri.simplices]                                # (s, r+1, r)
    vol = np.abs(np.linalg.det(S[:, 1:, :] - S[:, :1, :]))
    idx = rng.choice(len(S), size=count, p=vol / vol.sum())
    lam = rng.dirichlet(np.ones(r + 1), size=count)     # (count, r+1)
    y = np.einsum("ki,kij->kj", lam, S[idx])
    return origin + y @ basis.T


class Disturbance:
    """Base class: a source of disturbances w(k) ∈ R^p for one run or a batch."""

    dim: int

    def __init__(self) -> None:
        self.trials: int | None = None
        self.rng = np.random.default_rng()

    def reset(self, trials: int | None = None, seed: Any = None) -> Disturbance:
        """Start a new run (``trials=None``) or a batch of ``trials`` runs.

        Parameters
        ----------
        trials : int, optional
            Batch size T; None for one run.
        seed : int or numpy.random.SeedSequence, optional
            Seed of the random stream.

        Returns
        -------
        Disturbance
            self.
        """
        if trials is not None and (isinstance(trials, bool) or int(trials) < 1):
            raise InvalidInputError(f"trials must be a positive integer or None; got {trials}")
        self.trials = None if trials is None else int(trials)
        self.rng = np.random.default_rng(seed)
        self._reset_state()
        return self

    def _reset_state(self) -> None:
        """Hook for generators with memory."""

    def _count(self, x: Any) -> int | None:
        """Batch size implied by x ((T, n) -> T, (n,) -> None)."""
        xa = np.asarray(x)
        return xa.shape[0] if xa.ndim == 2 else None

    def __call__(self, k: int, x: Any) -> np.ndarray:
        T = self._count(x)
        if T is not None and self.trials not in (None, T):
            raise DimensionMismatchError(
                f"{type(self).__name__}: reset for {self.trials} trials, called with {T}")
        if T is None and self.trials is not None and self.trials != 1:
            raise DimensionMismatchError(
                f"{type(self).__name__}: reset for {self.trials} trials, called with one state")
        w = self._sample(k, x, 1 if T is None else T)
        return w[0] if T is None else w

    def _sample(self, k: int, x: Any, T: int) -> np.ndarray:  # pragma: no cover - abstract
        raise NotImplementedError


class Zero(Disturbance):
    """w(k) = 0 ∈ R^p (nominal runs).

    Parameters
    ----------
    dim : int
        p, the dimension of the disturbance space.
    """

    def __init__(self, dim: int):
        super().__init__()
        self.dim = int(dim)

    def _sample(self, k: int, x: Any, T: int) -> np.ndarray:
        return np.zeros((T, self.dim))


class Sinusoid(Disturbance):
    """w(k) = amplitude · sin(2π k dt / period + phase) · direction.

    The wave of 4.4 is ``Sinusoid(amplitude=0.2, period=7.0, dt=0.1)`` in the normalised
    moment w of the fin stabilizer (W = {B_w w : |w| <= 0.2}).  With
    ``random_phase=True`` each run (or trial of a batch) draws its phase uniformly.

    Parameters
    ----------
    amplitude, period, dt : float
        Amplitude, period (s) and sampling time (s).
    phase : float
        Phase (rad) when ``random_phase`` is False.
    direction : (p,) array, default [1.0]
        Direction in the disturbance space.
    random_phase : bool
        Draw the phase uniformly per run (or trial).
    """

    def __init__(self, amplitude: float = 0.2, period: float = 7.0, dt: float = 0.1,
                 phase: float = 0.0, direction: Any = None, random_phase: bool = False):
        super().__init__()
        for name, value in (("amplitude", amplitude), ("period", period), ("dt", dt),
                            ("phase", phase)):
            if not np.isfinite(float(value)):
                raise InvalidInputError(f"Sinusoid: {name} must be finite; got {value!r}")
        if not (period > 0 and dt > 0):
            raise InvalidInputError(f"period and dt must be positive; got {period}, {dt}")
        self.amplitude, self.period, self.dt = float(amplitude), float(period), float(dt)
        self.phase = float(phase)
        self.direction = np.ones(1) if direction is None else as_vector("direction", direction)
        self.dim = self.direction.size
        self.random_phase = bool(random_phase)
        self._phases: np.ndarray | None = None

    def _reset_state(self) -> None:
        self._phases = None

    def _sample(self, k: int, x: Any, T: int) -> np.ndarray:
        if self._phases is None or self._phases.size != T:
            self._phases = (self.rng.uniform(0, 2 * np.pi, T) if self.random_phase
                            else np.full(T, self.phase))
        s = self.amplitude * np.sin(2 * np.pi * k * self.dt / self.period + self._phases)
        return s[:, None] * self.direction[None, :]


class UniformInW(Disturbance):
    """Independent samples, uniformly distributed in W (see :func:`sample_uniform`).

    Parameters
    ----------
    W : Polytope or Zonotope
        Disturbance set (non-empty, bounded).
    """

    def __init__(self, W: Polytope | Zonotope):
        super().__init__()
        self.W = _polytope("W", W)
        if isinstance(self.W, Zonotope):
            _check_parallelotope(self.W)
        self.dim = W.dim
        self._prep = None

    def _sample(self, k: int, x: Any, T: int) -> np.ndarray:
        if isinstance(self.W, Zonotope):
            return _uniform_parallelotope(self.W, T, self.rng)
        return sample_uniform(self.W, T, self.rng)


class BangBang(Disturbance):
    """A random vertex of W, held for ``hold`` steps (hold = 1: a new vertex every step).

    Parameters
    ----------
    W : Polytope or Zonotope
        Disturbance set (non-empty, bounded).
    hold : int
        Steps each vertex is held.

    Notes
    -----
    For a Zonotope the "vertex" is a random corner c + G s, s ∈ {−1, 1}^q.
    """

    def __init__(self, W: Polytope | Zonotope, hold: int = 1):
        super().__init__()
        self.W = _polytope("W", W)
        self.dim = W.dim
        if int(hold) < 1:
            raise InvalidInputError(f"hold must be a positive integer; got {hold}")
        self.hold = int(hold)
        self._cur: np.ndarray | None = None

    def _reset_state(self) -> None:
        self._cur = None

    def _sample(self, k: int, x: Any, T: int) -> np.ndarray:
        if self._cur is None or self._cur.shape[0] != T or k % self.hold == 0:
            self._cur = _random_extreme_points(self.W, T, self.rng)
        return self._cur.copy()


class RateBounded(Disturbance):
    """Rate-bounded disturbance of chapter 5: w(k) = w(k−1) + v(k−1), v ∈ V, w ∈ W.

    (5.13) with F = G = I.  Each run chases a target drawn uniformly in W (a new target
    when reached, or with probability ``retarget`` per step): the step is
    v = λ (t − w) with the largest λ ∈ [0, 1] keeping v ∈ V (the gauge of V), so w stays
    in W by convexity and v in V by construction.  With ``vertex_targets=True`` the
    targets are vertices of W (bang-bang at the rate limit).  w(−1) is drawn uniformly
    in W, or given as ``w0``.

    Parameters
    ----------
    W : Polytope or Zonotope
        Disturbance set (non-empty, bounded).
    V : Polytope
        Rate set, containing the origin in its interior.
    w0 : (p,) array_like, optional
        w(−1).
    retarget : float
        Probability per step of drawing a new target.
    vertex_targets : bool
        Targets at vertices of W instead of uniform in W.
    """

    def __init__(self, W: Polytope | Zonotope, V: Polytope, w0: Any = None,
                 retarget: float = 0.05,
                 vertex_targets: bool = False):
        super().__init__()
        self.W = _polytope("W", W)
        self.V = _polytope("V", V)
        if V.dim != W.dim:
            raise DimensionMismatchError(f"V has dimension {V.dim} but W has {W.dim}")
        if not V.contains(np.zeros(V.dim)):
            raise InvalidInputError("V must contain the origin")
        self.dim = W.dim
        self.w0 = None if w0 is None else as_vector("w0", w0, size=W.dim)
        self.retarget = float(retarget)
        self.vertex_targets = bool(vertex_targets)
        A, b, _, _ = V.hrep()
        if np.any(b <= DEFAULT.zero):
            raise InvalidInputError("V must contain the origin in its interior (relative "
                                    "to R^p) for the rate-bounded generator")
        self._VA, self._Vb = A, b
        self._w: np.ndarray | None = None
        self._t: np.ndarray | None = None

    def _reset_state(self) -> None:
        self._w = None
        self._t = None

    def _targets(self, T: int) -> np.ndarray:
        if self.vertex_targets:
            return _random_extreme_points(self.W, T, self.rng)
        return sample_uniform(self.W, T, self.rng)

    @property
    def previous(self) -> np.ndarray | None:
        """The last value returned (w(k−1) for the next call)."""
        return None if self._w is None else self._w.copy()

    def _sample(self, k: int, x: Any, T: int) -> np.ndarray:
        if self._w is None or self._w.shape[0] != T:
            self._w = (np.repeat(self.w0[None, :], T, axis=0) if self.w0 is not None
                       else sample_uniform(self.W, T, self.rng))
            self._t = self._targets(T)
        assert self._t is not None
        d = self._t - self._w
        gauge = np.max((d @ self._VA.T) / self._Vb[None, :], axis=1)
        lam = np.minimum(1.0, 1.0 / np.maximum(gauge, 1e-300))
        self._w = self._w + lam[:, None] * d
        reached = lam >= 1.0
        redraw = reached | (self.rng.random(T) < self.retarget)
        if np.any(redraw):
            self._t[redraw] = self._targets(int(redraw.sum()))
        return self._w.copy()


class Filtered(Disturbance):
    """Low-pass filtered disturbance: w(k) = a w(k−1) + (1 − a) s(k), s(k) ∈ W.

    s(k) is uniform in W (or a vertex with ``source="vertex"``); the convex combination
    keeps w in W and bounds its rate by (1 − a) · diam(W).  w(−1) = 0 if 0 ∈ W, else a
    uniform sample.

    Parameters
    ----------
    W : Polytope or Zonotope
        Disturbance set (non-empty, bounded).
    a : float
        Filter pole in [0, 1).
    source : {"uniform", "vertex"}
        Distribution of s(k).
    """

    def __init__(self, W: Polytope | Zonotope, a: float = 0.9, source: str = "uniform"):
        super().__init__()
        self.W = _polytope("W", W)
        if not 0.0 <= a < 1.0:
            raise InvalidInputError(f"a must lie in [0, 1); got {a}")
        if source not in ("uniform", "vertex"):
            raise InvalidInputError(f"source must be 'uniform' or 'vertex'; got {source!r}")
        self.a = float(a)
        self.source = source
        self.dim = W.dim
        self._w: np.ndarray | None = None

    def _reset_state(self) -> None:
        self._w = None

    def _sample(self, k: int, x: Any, T: int) -> np.ndarray:
        if self._w is None or self._w.shape[0] != T:
            z = np.zeros(self.dim)
            self._w = (np.zeros((T, self.dim)) if self.W.contains(z)
                       else sample_uniform(self.W, T, self.rng))
        if self.source == "vertex":
            s = _random_extreme_points(self.W, T, self.rng)
        else:
            s = sample_uniform(self.W, T, self.rng)
        self._w = self.a * self._w + (1.0 - self.a) * s
        return self._w.copy()


class Adversarial(Disturbance):
    """Pushes the state toward its nearest constraint.

    With state constraints ``H x <= h`` (e.g. the closed-loop rows (G_u K + G_x) of Ω,
    or X) and the disturbance input E, each step finds the row j with the smallest
    normalised margin (h_j − H_j x)/‖H_j‖ and returns the vertex of W that maximises
    (Eᵀ H_j) · w, i.e. the disturbance that moves x fastest toward that constraint.
    A fraction ``explore`` of the steps uses a random vertex instead.

    Parameters
    ----------
    W : Polytope or Zonotope
        Disturbance set (non-empty, bounded).
    H : (r, n) array_like
        Constraint rows on the state.
    h : (r,) array_like
        Their bounds.
    E : (n, p) array_like, optional
        Disturbance input matrix (default identity).
    explore : float
        Fraction of random-vertex steps.

    Notes
    -----
    The maximiser of each row is precomputed once (``W.support_vector``: closed form for
    a Zonotope, an LP or a vertex scan for a Polytope); each step is then O(T r n).
    """

    def __init__(self, W: Polytope | Zonotope, H: Any, h: Any, E: Any = None,
                 explore: float = 0.0):
        super().__init__()
        self.W = _polytope("W", W)
        self.dim = W.dim
        H = as_matrix("H", H)
        self.H = H / np.linalg.norm(H, axis=1)[:, None]
        self.h = as_vector("h", h, size=H.shape[0]) / np.linalg.norm(H, axis=1)
        n = H.shape[1]
        Em = np.eye(n, W.dim) if E is None else as_matrix("E", E, rows=n, cols=W.dim)
        if E is None and n != W.dim:
            raise DimensionMismatchError(f"E is needed: H acts on R^{n}, W lies in R^{W.dim}")
        # the worst disturbance for each row: a maximiser of (Eᵀ H_j)·w over W
        D = self.H @ Em
        self._best = np.array([W.support_vector(d) for d in D]).reshape(D.shape[0], W.dim)
        self.explore = float(explore)

    def _sample(self, k: int, x: Any, T: int) -> np.ndarray:
        X = np.asarray(x, dtype=float).reshape(T, -1)
        margin = self.h[None, :] - X @ self.H.T
        j = np.argmin(margin, axis=1)
        w = self._best[j].copy()
        if self.explore > 0:
            r = self.rng.random(T) < self.explore
            if np.any(r):
                w[r] = _random_extreme_points(self.W, int(r.sum()), self.rng)
        return w


class FromArray(Disturbance):
    """A given sequence: (steps, p) for one run, or (T, steps, p) for a batch.

    Parameters
    ----------
    values : array_like
        The sequence(s).
    """

    def __init__(self, values: Any):
        super().__init__()
        arr = np.asarray(values, dtype=float)
        if arr.ndim not in (2, 3):
            raise InvalidInputError(f"values must have shape (steps, p) or (T, steps, p); "
                                    f"got {arr.shape}")
        self.values = arr
        self.dim = arr.shape[-1]

    def _sample(self, k: int, x: Any, T: int) -> np.ndarray:
        steps = self.values.shape[-2]
        if k >= steps:
            raise InvalidInputError(f"FromArray: step {k} beyond the {steps} given values")
        if self.values.ndim == 2:
            return np.repeat(self.values[k][None, :], T, axis=0)
        if self.values.shape[0] != T:
            raise DimensionMismatchError(
                f"FromArray holds {self.values.shape[0]} sequences, called with {T} trials")
        return self.values[:, k, :].copy()
