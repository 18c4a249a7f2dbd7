"""Ship fin stabilizer: the flagship case of chapters 4 and 5 (dissertation (4.43)–(4.54), 5.6).

The roll dynamics of a ship with stabilizer fins, sampled at ``T_s = 0.1 s`` (4.50)–(4.51),

.. math::

    x(k+1) = A_d x(k) + B_d u(k) + B_w w(k), \\qquad x = (\\phi, p),\\ u = \\alpha_m,

with the fin-saturation constraint (4.47) ``|alpha_m| <= 0.436 rad`` and the dynamic-stall
constraint (4.48) ``|alpha_e| = |(r_f/U) p + alpha_m| <= 0.41 rad``, the target set
``X_t = [-0.02, 0.02] x [-0.06, 0.06]``, horizon ``N = 10`` and the sinusoidal wave moment
of section 4.4 (period 7 s, magnitude ``0.2 I_phiphi``).

Data problems and the readings offered (see ``docs/data_readings.md``, 'Fin stabilizer'
and 'Chapter 5 example', and ``docs/reproduction_ch4_5.md``):

* **Signs (reading).**  With ``A_K = A_d + B_d K`` as written and the printed
  ``K = [-6.31, -3.66]`` the loop is unstable (eigenvalues ≈ 0.86, 1.60).

  - ``reading="a"``: the printed K is MATLAB's ``u = -K x``.  We keep ``B_d`` as printed
    and store ``K = +[6.31, 3.66]`` (always in the ``u = K x`` convention).  This is the
    physically consistent model (a positive fin angle gives a negative moment, as
    ``alpha_e = -alpha_pu - alpha_m`` and ``tau_c = K_alpha alpha_e`` say), but then the
    thesis's initial state ``[0, 0.45]`` lies outside the region of attraction.
  - ``reading="b"`` (default, reproduces the thesis's simulations): the input enters with
    the opposite sign, ``B_d -> -B_d`` (equivalently ``alpha_m -> -alpha_m`` in (4.48)),
    and ``u = K x`` with the printed K.  ``A_d + B_d K`` is stable and ``[0, 0.45]`` is
    recoverable.

  Both readings have the same closed-loop matrix ``A_K``; they differ in the sign with
  which the roll rate and the fin angle combine in the angle of attack.
* **Gain.**  ``gain="printed"`` uses the printed K; ``gain="lqr"`` solves the discrete
  Riccati equation with the stated weights ``Q = diag(10, 2)``, ``R = 10`` (or the
  ``lqr_Q``/``lqr_R`` given).  The stated weights do *not* reproduce the printed gain:
  ``R = 10`` gives ``K ≈ [-0.49, -0.48]``, ``R = 0.1`` gives ``K ≈ [-6.10, -3.64]``.
* **Disturbance.**  ``disturbance="ch4"``: ``|w| <= 0.2`` with ``W = {B_w w}`` (``B_w``
  already absorbs ``1/I_phiphi``); ``disturbance="ch5"``: the normalized moment ``|w| <= 1``
  with the rate bound ``|w(k+1) - w(k)| <= rate_bound`` (``None`` means ``r_w = inf``).
* **Continuous model.**  (4.49) does not match (4.51); (4.51) is the model, and only
  ``r_f = 4.22 m`` and ``U = 15 kn = 7.7167 m/s`` are taken from (4.49)/4.4.

Everything defined here is data plus closed-form formulas of the text ((4.52)–(4.54));
the set computations (mRPI, maximal RPI, region of attraction, MRIA) and the control laws
come from :mod:`robustsets` and :mod:`controllers`, called by the chapter-4 and chapter-5
functions (:func:`chapter4_design`, :func:`chapter4_loops`, :func:`run_closed_loop`,
:func:`chapter5_mria`, defined in ``cases/_fin_designs.py`` with their run cache and
re-exported here).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

import robustsets as rs
from controllers.lqr import lqr_gain
from robustsets.errors import InvalidInputError, UnstableSystemError
from robustsets.validation import as_matrix

from ._fin_designs import LOOP_STEPS as LOOP_STEPS
from ._fin_designs import LOOP_STEPS_QUICK as LOOP_STEPS_QUICK
from ._fin_designs import MPC_R as MPC_R
from ._fin_designs import MRIA_TOL as MRIA_TOL
from ._fin_designs import MRIA_TOL_QUICK as MRIA_TOL_QUICK
from ._fin_designs import MRPI_EPSILON as MRPI_EPSILON
from ._fin_designs import (
    Chapter4Design,
    Chapter5MRIA,
    ClosedLoop,
    chapter4_design,
    chapter4_loops,
    chapter5_mria,
    clear_cache,
    matched_M,
    run_closed_loop,
)

__all__ = [
    "A_PRINTED", "B_PRINTED", "BW_PRINTED", "K_PRINTED", "ALPHA_SAT", "ALPHA_STALL",
    "R_F", "U_KNOTS", "U_MS", "TS", "HORIZON", "X0", "XT_PHI", "XT_P", "WAVE_PERIOD",
    "LQR_Q", "LQR_R", "FinStabilizer", "wave_moment",
    "Chapter4Design", "ClosedLoop", "Chapter5MRIA", "chapter4_design", "chapter4_loops",
    "chapter5_mria", "run_closed_loop", "matched_M", "clear_cache",
]

# ----------------------------------------------------------------------------- printed data
#: (4.51) as printed
A_PRINTED = np.array([[0.99, 0.095], [-0.08, 0.90]])
B_PRINTED = np.array([[-0.007], [-0.142]])
BW_PRINTED = np.array([[0.004], [0.095]])
#: the printed feedback gain of 4.4
K_PRINTED = np.array([[-6.31, -3.66]])
#: (4.47) fin saturation and (4.48) dynamic-stall bound, rad
ALPHA_SAT = 0.436
ALPHA_STALL = 0.41
#: fin radius (4.49) and forward speed (4.4); 1 kn = 1852 m / 3600 s
R_F = 4.22
U_KNOTS = 15.0
U_MS = U_KNOTS * 1852.0 / 3600.0
#: sampling period of (4.50), s
TS = 0.1
#: horizon of 4.4
HORIZON = 10
#: the initial state of Figs. 4.2–4.5, (rad, rad/s)
X0 = np.array([0.0, 0.45])
#: target set X_t of 4.4: |phi| <= 0.02 rad, |p| <= 0.06 rad/s
XT_PHI = 0.02
XT_P = 0.06
#: wave period of the sinusoidal moment of 4.4, s
WAVE_PERIOD = 7.0
#: the LQR weights stated in 4.4
LQR_Q = np.diag([10.0, 2.0])
LQR_R = 10.0

_READINGS = ("a", "b")
_GAINS = ("printed", "lqr")
_DISTURBANCES = ("ch4", "ch5")
_W_MAX = {"ch4": 0.2, "ch5": 1.0}


def wave_moment(steps: int, *, amplitude: float = 0.2, period: float = WAVE_PERIOD,
                ts: float = TS, phase: float = 0.0) -> np.ndarray:
    """The sinusoidal normalized wave moment of 4.4: ``w(k) = a sin(2 pi k T_s / T + phase)``.

    ``w = tau_w / I_phiphi``; the thesis uses ``a = 0.2`` (magnitude ``0.2 I_phiphi``) and
    ``T = 7 s``.

    Parameters
    ----------
    steps : int
        Number of samples.
    amplitude : float
        a.
    period : float
        T in seconds.
    ts : float
        Sampling time in seconds.
    phase : float
        Phase in radians.

    Returns
    -------
    numpy.ndarray
        (steps, 1) array, one disturbance per row.

    Raises
    ------
    InvalidInputError
        Negative or non-integer steps, non-positive period.

    Notes
    -----
    O(steps).
    """
    if int(steps) != steps or steps < 0:
        raise InvalidInputError(f"steps must be a non-negative integer; got {steps!r}")
    if not period > 0:
        raise InvalidInputError(f"period must be positive; got {period!r}")
    k = np.arange(int(steps))
    return (amplitude * np.sin(2.0 * np.pi * k * ts / period + phase))[:, None]


@dataclass(frozen=True, eq=False)
class FinStabilizer:
    """The fin-stabilizer case of chapters 4 and 5 as one immutable record.

    Build it with :meth:`from_dissertation`; the fields are the data of the chosen reading.

    Attributes
    ----------
    reading : "a" or "b"
        Sign reading (module docstring); "b" reproduces the thesis's simulations.
    gain : "printed" or "lqr"
    disturbance : "ch4" or "ch5"
    rate_bound : float or None
        Chapter-5 rate bound ``r_w`` on the normalized moment (None: ``r_w = inf``).
    A : (2, 2) array, ``A_d`` of (4.51).
    B : (2, 1) array, ``B_d`` of (4.51) with the sign of the reading.
    Bw : (2, 1) array, ``B_w`` of (4.51) (moment normalized by ``I_phiphi``).
    K : (1, 2) array, feedback gain, ``u = K x``.
    w_max : float, ``|w| <= w_max`` (0.2 in chapter 4, 1 in chapter 5).
    rf_over_U : float, ``r_f / U`` of (4.45), s.
    alpha_sat, alpha_stall : float, the bounds of (4.47) and (4.48), rad.
    N : int, horizon.
    Ts : float, sampling period, s.
    x0 : (2,) array, initial state of Figs. 4.2–4.5.
    lqr_Q, lqr_R : the LQR weights (used when ``gain="lqr"``; kept for the record).
    """

    reading: str
    gain: str
    disturbance: str
    rate_bound: float | None
    A: np.ndarray = field(repr=False)
    B: np.ndarray = field(repr=False)
    Bw: np.ndarray = field(repr=False)
    K: np.ndarray
    w_max: float
    rf_over_U: float
    alpha_sat: float = ALPHA_SAT
    alpha_stall: float = ALPHA_STALL
    N: int = HORIZON
    Ts: float = TS
    x0: np.ndarray = field(default_factory=lambda: X0.copy(), repr=False)
    lqr_Q: np.ndarray = field(default_factory=lambda: LQR_Q.copy(), repr=False)
    lqr_R: float = LQR_R

    # --------------------------------------------------------------------- construction
    @classmethod
    def from_dissertation(cls, reading: str = "b", gain: str = "printed",
                          disturbance: str = "ch4", rate_bound: float | None = None, *,
                          lqr_Q: Any = None, lqr_R: float | None = None,
                          N: int = HORIZON) -> FinStabilizer:
        """The case data of (4.43)–(4.54), 4.4 and 5.6 in the chosen reading.

        Parameters
        ----------
        reading : {"b", "a"}
            "b" (default): ``B_d -> -B_d`` and ``u = K x`` with the printed K.  "a": ``B_d``
            as printed and the printed K read as ``u = -K x`` (stored as ``K = -K_printed``).
        gain : {"printed", "lqr"}
            The printed K, or the LQR gain for ``lqr_Q`` (default ``diag(10, 2)``) and
            ``lqr_R`` (default 10) on the reading's ``(A_d, B_d)``.
        disturbance : {"ch4", "ch5"}
            ``|w| <= 0.2`` (chapter 4) or ``|w| <= 1`` (chapter 5, normalized moment).
        rate_bound : float or None
            Chapter-5 rate bound ``r_w``; None means ``r_w = inf``.  Only with "ch5".
        lqr_Q : (2, 2) array_like, optional
            State weight of the LQR gain (default ``diag(10, 2)``), with ``gain="lqr"``.
        lqr_R : float, optional
            Input weight of the LQR gain (default 10), with ``gain="lqr"``.
        N : int
            Horizon (4.4 uses 10).

        Returns
        -------
        FinStabilizer
            The case record.

        Raises
        ------
        InvalidInputError
            For an unknown option, a rate bound with "ch4", or a non-positive rate bound.
        UnstableSystemError
            If ``A_d + B_d K`` is not Schur stable (e.g. a custom LQR weight never is, but
            this guards the data).
        """
        if reading not in _READINGS:
            raise InvalidInputError(f"reading must be one of {_READINGS}; got {reading!r}")
        if gain not in _GAINS:
            raise InvalidInputError(f"gain must be one of {_GAINS}; got {gain!r}")
        if disturbance not in _DISTURBANCES:
            raise InvalidInputError(
                f"disturbance must be one of {_DISTURBANCES}; got {disturbance!r}")
        if rate_bound is not None:
            if disturbance != "ch5":
                raise InvalidInputError("rate_bound is a chapter-5 option: use disturbance='ch5'")
            if not (np.isfinite(rate_bound) and rate_bound > 0):
                raise InvalidInputError(f"rate_bound must be positive and finite or None; "
                                        f"got {rate_bound!r}")
            rate_bound = float(rate_bound)
        if int(N) != N or N < 1:
            raise InvalidInputError(f"N must be a positive integer; got {N!r}")
        A = A_PRINTED.copy()
        B = B_PRINTED.copy() if reading == "a" else -B_PRINTED
        Q = LQR_Q.copy() if lqr_Q is None else as_matrix("lqr_Q", lqr_Q, rows=2, cols=2)
        R = LQR_R if lqr_R is None else float(lqr_R)
        if gain == "printed":
            K = K_PRINTED.copy() if reading == "b" else -K_PRINTED
        else:
            K = lqr_gain(A, B, Q, R)
        rho = max(abs(np.linalg.eigvals(A + B @ K)))
        if rho >= 1.0:
            raise UnstableSystemError(
                f"A_d + B_d K has spectral radius {rho:.4f} >= 1 (reading={reading!r}, "
                f"gain={gain!r})")
        return cls(reading=reading, gain=gain, disturbance=disturbance, rate_bound=rate_bound,
                   A=A, B=B, Bw=BW_PRINTED.copy(), K=K, w_max=_W_MAX[disturbance],
                   rf_over_U=R_F / U_MS, N=int(N), lqr_Q=Q, lqr_R=R)

    def replace(self, **changes: Any) -> FinStabilizer:
        """A new case with the :meth:`from_dissertation` options changed.

        Parameters
        ----------
        **changes
            Options of :meth:`from_dissertation` to change.

        Returns
        -------
        FinStabilizer
            The new case.
        """
        opts: dict[str, Any] = dict(
            reading=self.reading, gain=self.gain, disturbance=self.disturbance,
            rate_bound=self.rate_bound, lqr_Q=self.lqr_Q, lqr_R=self.lqr_R, N=self.N)
        opts.update(changes)
        if opts["disturbance"] == "ch4":
            opts["rate_bound"] = changes.get("rate_bound")
        return FinStabilizer.from_dissertation(**opts)

    @property
    def key(self) -> tuple:
        """Hashable identity of the options (used to cache set computations)."""
        return (self.reading, self.gain, self.disturbance, self.rate_bound, self.N,
                tuple(np.round(self.lqr_Q, 12).ravel()), self.lqr_R)

    # --------------------------------------------------------------------- derived data
    @property
    def A_K(self) -> np.ndarray:
        """Closed-loop matrix ``A_K = A_d + B_d K`` (4.4)."""
        return self.A + self.B @ self.K

    @property
    def c_u(self) -> float:
        """``c_u = 1`` of (4.53)."""
        return 1.0

    @property
    def c_x(self) -> np.ndarray:
        """``c_x = [0, r_f/U]`` of (4.53), shape (2,)."""
        return np.array([0.0, self.rf_over_U])

    @property
    def W_scalar(self) -> rs.Polytope:
        """The moment interval ``{w : |w| <= w_max}`` (1-D)."""
        return rs.Polytope.box([-self.w_max], [self.w_max])

    @property
    def W(self) -> rs.Polytope:
        """State disturbance set ``W = {B_w w : |w| <= w_max}`` of 4.4 (a segment in R^2)."""
        return rs.Polytope.from_vrep(np.array([self.Bw[:, 0], -self.Bw[:, 0]]) * self.w_max)

    @property
    def V(self) -> rs.Polytope:
        """Chapter-5 rate set ``{v : |v| <= r_w}``; for ``r_w = inf`` the interval
        ``W - W = [-2 w_max, 2 w_max]``, which leaves ``w(k)`` free in W."""
        r = 2.0 * self.w_max if self.rate_bound is None else min(self.rate_bound,
                                                                2.0 * self.w_max)
        return rs.Polytope.box([-r], [r])

    @property
    def Omega(self) -> rs.Polytope:
        """The (u, x) constraint set of (4.2) from (4.47)–(4.48), u first (an unbounded
        polyhedron in R^3: the roll angle is not constrained).

        ``Omega = {(u, x) : |c_u u + c_x x| <= alpha_stall, |u| <= alpha_sat}``.
        """
        row_e = np.r_[self.c_u, self.c_x]
        row_m = np.array([1.0, 0.0, 0.0])
        A = np.array([row_e, -row_e, row_m, -row_m])
        b = np.array([self.alpha_stall, self.alpha_stall, self.alpha_sat, self.alpha_sat])
        return rs.Polytope.from_hrep(A, b)

    @property
    def X_t(self) -> rs.Polytope:
        """Target set ``X_t = [-0.02, 0.02] x [-0.06, 0.06]`` of 4.4."""
        return rs.Polytope.box([-XT_PHI, -XT_P], [XT_PHI, XT_P])

    def alpha_e(self, x: Any, u: Any) -> np.ndarray:
        """Angle of attack as constrained in (4.48): ``c_u u + c_x x``.

        In reading "b" this is ``alpha_e`` of the sign-flipped input.

        Parameters
        ----------
        x : (k, 2) or (2,) array_like
            States (rows).
        u : (k,) array_like
            Inputs.

        Returns
        -------
        numpy.ndarray
            (k,) angles of attack.
        """
        X = np.atleast_2d(np.asarray(x, dtype=float))
        U = np.asarray(u, dtype=float).reshape(-1)
        return self.c_u * U + X @ self.c_x

    def tightening(self, i: int) -> tuple[float, float]:
        """Sums of (4.52): ``(sum_{j<i} h_{A_K^j W}(c_x + c_u K), sum_{j<i} h_{A_K^j W}(K))``.

        Parameters
        ----------
        i : int
            Number of summed steps.

        Returns
        -------
        tuple of float
            The tightening of the stall row and of the saturation row.

        Notes
        -----
        For the segment ``W = {B_w w : |w| <= w_max}``,
        ``h_{A_K^j W}(d) = w_max |d A_K^j B_w|``.  O(i n^2).
        """
        de = self.c_x + self.c_u * self.K[0]
        dm = self.K[0]
        se = sm = 0.0
        M = np.eye(2)
        for _ in range(int(i)):
            g = M @ self.Bw[:, 0]
            se += self.w_max * abs(de @ g)
            sm += self.w_max * abs(dm @ g)
            M = self.A_K @ M
        return se, sm

    def X_N(self, i: int | None = None) -> rs.Polytope:
        """The set ``X_N`` of (4.54) (``i = N`` by default): the states whose LQR input
        ``u = K x`` meets the constraints of ``Omega_i`` of (4.52).  Bounded as K and
        ``c_x + c_u K`` are independent.

        Parameters
        ----------
        i : int, optional
            Tightening index (default N).

        Returns
        -------
        Polytope
            ``X_i`` with four rows.

        Notes
        -----
        O(N n^2).
        """
        i = self.N if i is None else int(i)
        se, sm = self.tightening(i)
        de = self.c_x + self.c_u * self.K[0]
        dm = self.K[0]
        A = np.array([de, -de, dm, -dm])
        b = np.array([self.alpha_stall - se] * 2 + [self.alpha_sat - sm] * 2)
        return rs.Polytope.from_hrep(A, b)

    def disturbance_generator(self, kind: str = "sinusoid") -> Any:
        """A disturbance generator of :mod:`controllers.robust` for the moment ``w``.

        ``"sinusoid"``: the wave of 4.4, ``Sinusoid(amplitude=w_max, period=7, dt=T_s)``
        (0.2 in chapter 4: the thesis's magnitude ``0.2 I_phiphi``).  ``"random"``: uniform
        in ``[-w_max, w_max]`` (``UniformInW``), or ``RateBounded`` when ``r_w`` is set.
        ``"extreme"``: a random vertex ``±w_max`` each step (``BangBang``).
        ``"adversarial"``: the vertex pushing the state toward the nearest of the
        closed-loop constraints ``|(c_x + c_u K) x| <= alpha_stall``, ``|K x| <= alpha_sat``
        (``Adversarial`` with ``E = B_w``).

        Parameters
        ----------
        kind : {"sinusoid", "random", "extreme", "adversarial"}
            The generator.

        Returns
        -------
        Disturbance
            A generator of :mod:`controllers.robust.disturbances`.

        Raises
        ------
        InvalidInputError
            Unknown kind.
        """
        from controllers import robust as cr

        Wm = self.W_scalar
        if kind == "sinusoid":
            return cr.Sinusoid(amplitude=self.w_max, period=WAVE_PERIOD, dt=self.Ts)
        if kind == "random":
            return cr.UniformInW(Wm) if self.rate_bound is None else cr.RateBounded(Wm, self.V)
        if kind == "extreme":
            return cr.BangBang(Wm)
        if kind == "adversarial":
            de = self.c_x + self.c_u * self.K[0]
            H = np.array([de, -de, self.K[0], -self.K[0]])
            h = np.array([self.alpha_stall] * 2 + [self.alpha_sat] * 2)
            return cr.Adversarial(Wm, H, h, E=self.Bw)
        raise InvalidInputError(
            f"kind must be 'sinusoid', 'random', 'extreme' or 'adversarial'; got {kind!r}")

    def disturbance_sequence(self, steps: int, kind: str = "sinusoid", *,
                             seed: int = 0) -> np.ndarray:
        """``steps`` moments ``w(k)`` of a state-independent generator.

        Parameters
        ----------
        steps : int
            Number of samples.
        kind : {"sinusoid", "random", "extreme"}
            As :meth:`disturbance_generator` (not "adversarial": it needs the state).
        seed : int
            Seed of the generator (reproducible sequences).

        Returns
        -------
        numpy.ndarray
            (steps, 1) moments.
        """
        if kind == "adversarial":
            raise InvalidInputError("kind='adversarial' depends on the state: pass "
                                    "case.disturbance_generator('adversarial') to run_closed_loop")
        gen = self.disturbance_generator(kind).reset(None, seed)
        x = np.zeros(2)
        return np.array([gen(k, x) for k in range(int(steps))]).reshape(int(steps), 1)

    def as_dict(self) -> dict[str, Any]:
        """Plain-number summary of the case (for JSON files).

        Returns
        -------
        dict
            Options, matrices, bounds, horizon and initial state.
        """
        return {
            "reading": self.reading, "gain": self.gain, "disturbance": self.disturbance,
            "rate_bound": self.rate_bound, "A_d": self.A, "B_d": self.B, "B_w": self.Bw,
            "K": self.K, "A_K": self.A_K, "eig_A_K": np.abs(np.linalg.eigvals(self.A_K)),
            "w_max": self.w_max, "rf_over_U": self.rf_over_U, "alpha_sat": self.alpha_sat,
            "alpha_stall": self.alpha_stall, "N": self.N, "Ts": self.Ts, "x0": self.x0,
        }
