"""The compiled (numba) evaluation of a generated model: one object per model.

:class:`ModelKernels` prints the kernel plans of a
:class:`~controllers.nmpc.model.derivatives.CompiledModel` as numba source
(:mod:`.model_kernels`), imports it from the content-hashed cache file of
:func:`controllers.nmpc.cache_dir <controllers.nmpc.compiled.cache_dir>`, compiles it (or
loads numba's disk cache) and evaluates it.  The model's generated NumPy code is the
reference; the tests compare the two on every evaluation method.
"""

from __future__ import annotations

import hashlib
import warnings
from pathlib import Path
from typing import TYPE_CHECKING, Any, cast

import numpy as np

from .. import compiled as switch

if TYPE_CHECKING:
    from ..model.derivatives import CompiledModel

__all__ = ["ModelKernels", "f64", "generator_digest"]


def f64(a: np.ndarray) -> np.ndarray:
    """``a`` as a writeable C-contiguous float64 array (no copy when it is one).

    Parameters
    ----------
    a
        An array.

    Returns
    -------
    numpy.ndarray
        ``a`` itself or a float64 copy, so that every kernel sees one numba signature.
    """
    if a.dtype == np.float64 and a.flags.c_contiguous and a.flags.writeable:
        return a
    return np.array(a, dtype=np.float64, order="C")


_GEN_DIGEST: list[str] = []
_GRAD_DIGEST: list[str] = []


def _gradients_digest() -> str:
    """Hash of the gradient kernel's source, which the generated drivers call."""
    if not _GRAD_DIGEST:
        text = (Path(__file__).parent / "gradient_kernels.py").read_bytes()
        _GRAD_DIGEST.append(hashlib.sha256(text).hexdigest()[:20])
    return _GRAD_DIGEST[0]


def generator_digest() -> str:
    """Hash of the numba code generators' sources (read once per process).

    Returns
    -------
    str
        20 hex digits; part of the name of a model's "compiled here" marker.
    """
    if not _GEN_DIGEST:
        from . import driver_source, model_kernels

        text = (Path(model_kernels.__file__).read_bytes()
                + Path(driver_source.__file__).read_bytes())
        _GEN_DIGEST.append(hashlib.sha256(text).hexdigest()[:20])
    return _GEN_DIGEST[0]


class ModelKernels:
    """The compiled kernels of one model, built on first use (see :meth:`module`).

    Parameters
    ----------
    model
        The model whose generated kernels are compiled.

    Attributes
    ----------
    calls
        Evaluations counted towards the model's ``jit_after`` threshold.
    threshold
        The threshold used when ``jit_after`` is None (fixed at the first evaluation).
    mod
        The imported kernel module, or None before it is built.
    failed
        True when building failed (the model then keeps its NumPy path).
    """

    def __init__(self, model: CompiledModel, threshold: int):
        self.model = model
        self.calls = 0
        self.threshold = threshold
        self.mod: Any = None
        self.failed = False
        self._sweep: dict[str, Any] = {}
        self._shapes: dict[int, tuple[tuple[int, int], ...]] = {}  # trajectory shapes by N
        self._tape_shapes: dict[int, Any] = {}  # tape layout by N

    def module(self) -> Any:
        """The module of compiled kernels when the compiled path is on, else None.

        Returns
        -------
        module or None
            The kernels; None while the model's ``jit_after`` evaluations are not used up,
            when the compiled path is off, or when building failed.

        Notes
        -----
        The first ``jit_after`` evaluations of a model take the NumPy kernels (see
        :class:`~controllers.nmpc.model.derivatives.CompiledModel` for the default rule); then
        the module is built: the kernel plans are printed as numba source (:mod:`.model_kernels`),
        imported from the content-hashed cache file and compiled (or loaded from numba's disk
        cache) by one evaluation of every kernel at K = 1.  If that fails (e.g. a sympy
        function numba cannot compile), a RuntimeWarning is issued once and the model keeps its
        NumPy path.
        """
        if self.mod is not None:
            return self.mod if switch.enabled() else None
        if self.failed:
            return None
        if self.calls == 0 and self.model.jit_after is None and self.marker_exists():
            self.threshold = 0  # compiled here before: load from the disk cache
        self.calls += 1
        after = self.threshold if self.model.jit_after is None else self.model.jit_after
        if self.calls <= after or not switch.enabled():
            return None
        return self._build()

    def build(self) -> Any:
        """Compile the kernels now (or load them from numba's disk cache), whatever the
        ``jit_after`` threshold says.

        Returns
        -------
        module or None
            The kernels; None when the compiled path is off or building failed.

        Notes
        -----
        For callers that time the model afterwards (the benchmarks, a real-time loop's
        set-up): the compile (seconds, once per machine) or the cache load happens here,
        not at the ``jit_after``-th evaluation inside the timed loop.  A cache load takes
        0.03-0.1 s per model, plus 0.3-0.5 s in the first numba load of a process (numba
        initialises its typing and target contexts there, whichever kernel comes first).
        Cost: as one :meth:`module` call that builds.
        """
        if self.mod is not None:
            return self.mod if switch.enabled() else None
        if self.failed or not switch.enabled():
            return None
        return self._build()

    def _build(self) -> Any:
        """Print, import and warm the kernel module (see :meth:`module`)."""
        from . import driver_source as drivers
        from . import model_kernels as gen

        m = self.model
        g = m.generated
        loops = [g["state_values"], g["state_full"], g["terminal_values"], g["terminal_full"]]
        inline = []
        if m.integrator is None:
            loops += [g["stage_values"], g["stage_full"]]
            points = [g["dyn_values"]]  # (only the rollout driver evaluates it)
        else:
            loops += [g["cost_values"]]
            inline = [g["cost_first"]]  # (only rk_first evaluates it, as a loop)
            points = [g["ode_values"], g["ode_jac"], g["ode_hess_z"], g["cost_hess_z"]]
        # the plans the drivers evaluate pointwise as point kernels, their stacked loops
        # calling them
        parts = [gen.module_header()]
        exact = {"ode_values", "dyn_values"}  # f itself: libm's pow, as the reference
        parts += [gen.kernel_source(cast(Any, k).plan, point=True,
                                    libm_pow=cast(Any, k).plan.name in exact)
                  for k in loops + points]
        parts += [gen.kernel_source(cast(Any, k).plan, point=False) for k in loops]
        parts += [gen.kernel_source(cast(Any, k).plan, point=None) for k in inline]
        if m.integrator is not None:
            A, b = m.tableau
            parts.append(drivers.rk_source(A, b, m.h, m.substeps, m.nx, m.nu))
        parts.append(drivers.eval_source(m.nx, m.nu, m.nc, m.ncs, m.integrator is not None,
                                     _gradients_digest()))
        try:
            mod = switch.module_from_source("".join(parts), "model")
            self._warmup(mod)
        except Exception as exc:  # numba typing/lowering errors have many classes
            self.failed = True
            warnings.warn(
                f"compiled model kernels unavailable ({type(exc).__name__}: {exc}); "
                "using the NumPy kernels", RuntimeWarning, stacklevel=3,
            )
            return None
        self.mod = mod
        self._marker_write()
        return mod

    def _marker(self) -> Path:
        """Marker file saying "this model's kernels were compiled on this machine": named
        by a hash of the generated NumPy sources (which determine the numba source), the
        discretisation and the code generator, so it costs no numba import or printing."""
        key = hashlib.sha256()
        key.update(generator_digest().encode())
        key.update(_gradients_digest().encode())
        key.update(repr(self.model.integrator).encode())
        for fun in self.model.generated.values():
            key.update(cast(Any, fun).source.encode())
        return switch.cache_dir() / f"_rs_compiled_{key.hexdigest()[:20]}"

    def marker_exists(self) -> bool:
        """True when this model's kernels were compiled on this machine before.

        Returns
        -------
        bool
            Whether the marker file exists in the cache directory.
        """
        try:
            return self._marker().exists()
        except OSError:  # no writable cache directory: nothing was compiled before
            return False

    def _marker_write(self) -> None:
        try:
            self._marker().touch()
        except OSError:
            pass

    def _warmup(self, mod: Any) -> None:
        """Compile (or load) the kernels an SQP step calls, once on K = 1 zeros: the
        linearisation, merit and rollout drivers, and the stacked loops of the constraint values
        and the shift (InPA's warm start, the terminal co-state); the state-constraint
        loops only for a model with state constraints (ncs > 0: the solvers call them
        only then, measured on the pendulum MPC).  The other loops and the stand-alone
        Runge-Kutta drivers (``CompiledModel.stage_first`` etc.) compile at their first
        call."""
        m = self.model
        nx, nu, nc, ncs = m.nx, m.nu, m.nc, m.ncs
        X, U = np.zeros((2, nx)), np.zeros((1, nu))
        with np.errstate(all="ignore"):
            lin = self.linearize(mod, X, U, np.zeros((2, nx)), np.zeros((1, nc)),
                                 np.zeros((2, ncs)))
            lin[-1]()
            self.merit(mod, X, U, np.zeros(nx))
            self.rollout(mod, np.zeros(nx), U)
            self.terminal(mod, X, True)
            if ncs:
                self.state_full(mod, X, np.zeros((2, ncs)))
                self.state_values(mod, X)
            if m.integrator is None:
                self.discrete(mod, X[:1], U, None, None)
            else:
                Cv = np.zeros((1, nc))
                mod.cost_values(X[:1], U, np.zeros(1), Cv)

    def linearize(self, mod: Any, x: np.ndarray, u: np.ndarray, lam: np.ndarray,
                  mu: np.ndarray, mub: np.ndarray) -> tuple[Any, ...]:
        r"""Every array of a linearisation along a trajectory in one compiled call.

        Parameters
        ----------
        mod
            The kernel module (from :meth:`module`).
        x, u
            States (N+1, nx) and inputs (N, nu), float64 of these shapes (see
            :meth:`trajectory`).
        lam, mu, mub
            Co-states (N+1, nx), multipliers (N, nc) and (N+1, ncs).

        Returns
        -------
        tuple
            ``(F, L, C, fx, fu, Lx, Lu, Cx, Cu, Cb, Cbx, Phix, Sxx_N, Hu, hx, defect,
            scal, hessians)``: the fields of
            :class:`~controllers.nmpc.problem.Linearization` (fresh C-contiguous
            float64 arrays), ``scal = (Phi, J, sum|defect|, sum max(C, 0),
            sum_{k>=1} max(C-bar, 0))`` and ``hessians()`` returning (Hxx, Hxu, Huu) of
            the Hamiltonian with :math:`\bar\mu^T\bar C_{xx}` added at k >= 1 (for a
            Runge-Kutta model the reverse sweep runs when it is called, on private copies
            of the inputs).  Cost O(N): one driver call (``lin_first`` / ``lin_full`` of
            :func:`~.model_kernels.eval_source`) and about twenty array allocations.
        """
        m = self.model
        N, nx, nu, nc, ncs = u.shape[0], m.nx, m.nu, m.nc, m.ncs
        z = np.zeros
        x, u, lam, mu, mub = f64(x), f64(u), f64(lam), f64(mu), f64(mub)
        out = (z((N, nx)), z(N), z((N, nc)), z((N, nx, nx)), z((N, nx, nu)), z((N, nx)),
               z((N, nu)), z((N, nc, nx)), z((N, nc, nu)), z((N + 1, ncs)),
               z((N + 1, ncs, nx)), z((1, nx)), z((1, nx, nx)), z((nx, nx)), z((N, nu)),
               z((N + 1, nx)), z((N, nx)))
        scal = z(5)
        if m.integrator is None:
            H = (z((N, nx, nx)), z((N, nx, nu)), z((N, nu, nu)))
            mod.lin_full(x, u, lam, mu, mub, *out, *H, z((N + 1, nx, nx)), scal)

            def hessians() -> tuple[np.ndarray, ...]:
                return H
        else:
            tape = self._tape(N)
            mod.lin_first(x, u, lam, mu, mub, *out, *tape, scal)

            def hessians() -> tuple[np.ndarray, ...]:
                Y, DY, GX, G, XC, UC, LC, MC = tape
                H = (z((N, nx, nx)), z((N, nx, nu)), z((N, nu, nu)))
                mod.rk_second(XC, UC, Y, DY, GX, LC, MC, *H)
                if ncs:  # (G = 0 without state constraints)
                    H[0][1:] += G[1:N]
                return H
        PX = out[11]
        return (*out[:11], PX[0], *out[13:], scal, hessians)

    def _tape(self, N: int) -> tuple[np.ndarray, ...]:
        """Zeroed tape of ``lin_first`` as views of one block: stage points, their
        Jacobians, the ODE Jacobians, the Hessians of mubar^T C-bar, private copies of
        x(k), u(k), lambda(k+1), mu(k).  (One block, not eight arrays: at N = 1000 eight
        fresh arrays per call made the C allocator hand 2 MB back to the system and
        fault it in again at every call, 512 page faults, 2.5x the time.)"""
        m = self.model
        nx, nu, nc = m.nx, m.nu, m.nc
        shapes = self._tape_shapes.get(N)
        if shapes is None:
            rows = m.substeps * len(m.tableau[1]) * N
            dims = ((rows, nx), (rows, nx, nx + nu), (rows, nx, nx), (N + 1, nx, nx),
                    (N, nx), (N, nu), (N, nx), (N, nc))
            spans, a = [], 0
            for d in dims:
                n = int(np.prod(d))
                spans.append((a, a + n, d))
                a += n
            shapes = (a, tuple(spans))
            self._tape_shapes[N] = shapes
        block = np.zeros(shapes[0])
        return tuple(block[a:b].reshape(d) for a, b, d in shapes[1])

    def merit(self, mod: Any, x: np.ndarray, u: np.ndarray, x0: np.ndarray
              ) -> tuple[float, float]:
        r"""The two parts of the :math:`\ell_1` merit function at a trajectory, one call.

        Parameters
        ----------
        mod
            The kernel module (from :meth:`module`).
        x, u
            States (N+1, nx) and inputs (N, nu), float64 of these shapes.
        x0
            The initial state (nx,).

        Returns
        -------
        tuple
            :math:`(J, \|x(0) - x_0\|_1 + \sum_k \|f(x_k, u_k) - x_{k+1}\|_1
            + \sum_k \|\max(C_k, 0)\|_1 + \sum_{k\ge1} \|\max(\bar C_k, 0)\|_1)`
            as floats (possibly non-finite).  Cost O(N): the rollout of the dynamics
            and the cost and constraint values in one driver call, no derivatives.
        """
        out = np.empty(2)
        mod.merit(f64(x), f64(u), f64(x0), out)
        J, viol = out.tolist()
        return J, viol

    def rollout(self, mod: Any, x0: np.ndarray, U: np.ndarray) -> np.ndarray:
        r"""Compiled ``CompiledModel.rollout``: :math:`x(0) = x_0,\ x(k+1) = f(x(k), u(k))`.

        Parameters
        ----------
        mod
            The kernel module (from :meth:`module`).
        x0
            Initial state (nx,).
        U
            Inputs (K, nu), float64.

        Returns
        -------
        numpy.ndarray
            States (K+1, nx), fresh.  Cost O(K): one driver call (``rollout`` of
            :mod:`.driver_source`), K (times RK stages and sub-steps) point-kernel
            evaluations of f, one allocation.
        """
        X = np.zeros((U.shape[0] + 1, self.model.nx))
        mod.rollout(f64(x0), f64(U), X)
        return X

    def trajectory(self, N: int, x: Any, u: Any, *more: Any) -> bool:
        """True when ``x``, ``u`` (and ``lam``, ``mu``, ``mub``) are float64 arrays of the
        shapes of a horizon of N stages, so the drivers may index them without checks.

        Parameters
        ----------
        N
            Horizon length.
        x, u
            States (N+1, nx) and inputs (N, nu).
        *more
            Optionally ``lam`` (N+1, nx), ``mu`` (N, nc), ``mub`` (N+1, ncs).

        Returns
        -------
        bool
            Whether every shape and dtype matches (anything else takes the NumPy path,
            which broadcasts or raises as it always did); O(1).
        """
        shapes = self._shapes.get(N)
        if shapes is None:
            m = self.model
            shapes = ((N + 1, m.nx), (N, m.nu), (N + 1, m.nx), (N, m.nc), (N + 1, m.ncs))
            self._shapes[N] = shapes
        for a, shape in zip((x, u, *more), shapes, strict=False):
            if type(a) is not np.ndarray or a.dtype.char != "d" or a.shape != shape:
                return False
        return True

    @staticmethod
    def stacked(*pairs: tuple[Any, int]) -> bool:
        """True when every input is a float64 2-D array ``(K, width)`` with one common K.

        Parameters
        ----------
        *pairs
            ``(array, width)`` pairs.

        Returns
        -------
        bool
            Whether the compiled loops may index the inputs (they do so without bounds
            checks; anything else takes the NumPy path).
        """
        K = -1
        for a, width in pairs:
            if type(a) is not np.ndarray or a.dtype.char != "d":
                return False
            sh = a.shape
            if len(sh) != 2 or sh[1] != width or (K >= 0 and sh[0] != K):
                return False
            K = sh[0]
        return True

    def discrete(self, mod: Any, X: np.ndarray, U: np.ndarray, LAM: np.ndarray | None,
                      MU: np.ndarray | None) -> tuple[np.ndarray, ...]:
        """Stage values, and with multipliers the derivatives, of a discrete-time model.

        Parameters
        ----------
        mod
            The kernel module (from :meth:`module`).
        X, U
            Stacked states and inputs.
        LAM, MU
            Multipliers, or None for the values only.

        Returns
        -------
        tuple
            As ``CompiledModel.stage_values`` (multipliers None) or ``stage_full``.
        """
        K, nx, nu, nc = X.shape[0], self.model.nx, self.model.nu, self.model.nc
        X, U = f64(X), f64(U)
        F, Lv, Cv = np.zeros((K, nx)), np.zeros(K), np.zeros((K, nc))
        if LAM is None or MU is None:
            mod.stage_values(X, U, F, Lv, Cv)
            return F, Lv, Cv
        out = (F, Lv, Cv, np.zeros((K, nx, nx)), np.zeros((K, nx, nu)), np.zeros((K, nx)),
               np.zeros((K, nu)), np.zeros((K, nc, nx)), np.zeros((K, nc, nu)),
               np.zeros((K, nx, nx)), np.zeros((K, nx, nu)), np.zeros((K, nu, nu)))
        mod.stage_full(X, U, f64(LAM), f64(MU), *out)
        return out

    def state_values(self, mod: Any, X: np.ndarray) -> np.ndarray:
        """Compiled ``CompiledModel.state_values``.

        Parameters
        ----------
        mod
            The kernel module (from :meth:`module`).
        X
            Stacked states.

        Returns
        -------
        numpy.ndarray
            (K, ncs).
        """
        out = np.zeros((X.shape[0], self.model.ncs))
        mod.state_values(f64(X), out)
        return out

    def state_full(self, mod: Any, X: np.ndarray, MUB: np.ndarray) -> tuple[np.ndarray, ...]:
        """Compiled ``CompiledModel.state_full``.

        Parameters
        ----------
        mod
            The kernel module (from :meth:`module`).
        X
            Stacked states.
        MUB
            State-constraint multipliers.

        Returns
        -------
        tuple
            (Cbar, Cbar_x, Hessian of μ̄ᵀC̄).
        """
        K, nx, ncs = X.shape[0], self.model.nx, self.model.ncs
        out = (np.zeros((K, ncs)), np.zeros((K, ncs, nx)), np.zeros((K, nx, nx)))
        mod.state_full(f64(X), f64(MUB), *out)
        return out

    def terminal(self, mod: Any, X: np.ndarray, full: bool) -> tuple[np.ndarray, ...]:
        """Compiled terminal cost (and derivatives).

        Parameters
        ----------
        mod
            The kernel module (from :meth:`module`).
        X
            Stacked states.
        full
            Also the gradient and Hessian.

        Returns
        -------
        tuple
            (Phi,) or (Phi, Phi_x, Phi_xx).
        """
        K, nx = X.shape[0], self.model.nx
        X = f64(X)
        if not full:
            P = np.zeros(K)
            mod.terminal_values(X, P)
            return (P,)
        out = (np.zeros(K), np.zeros((K, nx)), np.zeros((K, nx, nx)))
        mod.terminal_full(X, *out)
        return out

    def _sweep_cached(self, X: np.ndarray, U: np.ndarray) -> tuple[np.ndarray, ...] | None:
        """Stage points and x+ of the last compiled sweep when it was at (X, U).

        The point is compared by its float64 bytes (a tenth of the time of ``==``); where
        that differs from ``==`` (signed zeros, NaN) the sweep is recomputed or reused
        with the same numbers either way."""
        c = self._sweep
        key = c.get("key")
        if key is not None and key == self._key(X, U):
            return c["Y"], c["XK"]
        return None

    @staticmethod
    def _key(X: np.ndarray, U: np.ndarray) -> tuple[Any, ...]:
        return (X.shape, U.shape, np.asarray(X, dtype=np.float64).tobytes(),
                np.asarray(U, dtype=np.float64).tobytes())

    def _rk_values(self, mod: Any, X: np.ndarray, U: np.ndarray,
                       hit: tuple[np.ndarray, ...] | None) -> tuple[np.ndarray, ...]:
        K = X.shape[0]
        X, U = f64(X), f64(U)
        Lv, Cv = np.zeros(K), np.zeros((K, self.model.nc))
        if hit is None:
            Y = np.zeros((self.model.substeps * len(self.model.tableau[1]) * K, self.model.nx))
            XK = np.zeros((K, self.model.nx))
        else:
            Y, XK = hit
        mod.rk_values(X, U, Y, XK, hit is not None, Lv, Cv)
        return XK, Lv, Cv, Y

    def _rk_first(self, mod: Any, X: np.ndarray, U: np.ndarray,
                      hit: tuple[np.ndarray, ...] | None) -> tuple[Any, ...]:
        K, nx, nu, nc = X.shape[0], self.model.nx, self.model.nu, self.model.nc
        X, U = f64(X), f64(U)
        rows = self.model.substeps * len(self.model.tableau[1]) * K
        if hit is None:
            Y, XK = np.zeros((rows, nx)), np.zeros((K, nx))
        else:
            Y, XK = hit
        FX, FU = np.zeros((K, nx, nx)), np.zeros((K, nx, nu))
        DY, GX = np.zeros((rows, nx, nx + nu)), np.zeros((rows, nx, nx))
        Lv, Cv, Lx, Lu = np.zeros(K), np.zeros((K, nc)), np.zeros((K, nx)), np.zeros((K, nu))
        Cx, Cu = np.zeros((K, nc, nx)), np.zeros((K, nc, nu))
        mod.rk_first(X, U, Y, XK, hit is not None, FX, FU, DY, GX, Lv, Cv, Lx, Lu, Cx, Cu)
        return XK, Lv, Cv, FX, FU, Lx, Lu, Cx, Cu, (X, U, Y, XK, DY, GX)

    def _rk_second(self, mod: Any, X: np.ndarray, U: np.ndarray, tape: tuple[Any, ...],
                       LAM: np.ndarray, MU: np.ndarray) -> tuple[np.ndarray, ...]:
        K, nx, nu = X.shape[0], self.model.nx, self.model.nu
        Xt, Ut, Y, _, DY, GX = tape
        out = (np.zeros((K, nx, nx)), np.zeros((K, nx, nu)), np.zeros((K, nu, nu)))
        mod.rk_second(Xt, Ut, Y, DY, GX, f64(LAM), f64(MU), *out)
        return out

    def stage_values(self, mod: Any, X: np.ndarray, U: np.ndarray
                          ) -> tuple[np.ndarray, ...]:
        """Compiled ``CompiledModel.stage_values`` (the RK sweep is cached by its point).

        Parameters
        ----------
        mod
            The kernel module (from :meth:`module`).
        X, U
            Stacked states and inputs.

        Returns
        -------
        tuple
            (F, L, C).
        """
        if self.model.integrator is None:
            return self.discrete(mod, X, U, None, None)
        hit = self._sweep_cached(X, U)
        XK, Lv, Cv, Y = self._rk_values(mod, X, U, hit)
        if hit is None:
            c = self._sweep
            c["key"], c["Y"], c["XK"] = self._key(X, U), Y, XK
        return XK.copy(), Lv, Cv

    def stage_first(self, mod: Any, X: np.ndarray, U: np.ndarray, LAM: np.ndarray,
                         MU: np.ndarray) -> tuple[Any, ...]:
        """Compiled ``CompiledModel.stage_first``.

        Parameters
        ----------
        mod
            The kernel module (from :meth:`module`).
        X, U
            Stacked states and inputs.
        LAM, MU
            Multipliers.

        Returns
        -------
        tuple
            (F, L, C, fx, fu, Lx, Lu, Cx, Cu, hessians) with ``hessians()`` the compiled
            reverse sweep.
        """
        if self.model.integrator is None:
            r = self.discrete(mod, X, U, LAM, MU)
            return (*r[:9], lambda: r[9:])
        # private copies: the second-order pass may run after the caller's arrays have
        # been reused
        X, U = np.array(X, dtype=float), np.array(U, dtype=float)
        LAM, MU = np.array(LAM, dtype=float), np.array(MU, dtype=float)
        hit = self._sweep_cached(X, U)
        *first, tape = self._rk_first(mod, X, U, hit)
        if hit is None:
            c = self._sweep
            c["key"], c["Y"], c["XK"] = self._key(X, U), tape[2], tape[3]
        first[0] = first[0].copy()
        return (*first, lambda: self._rk_second(mod, X, U, tape, LAM, MU))

