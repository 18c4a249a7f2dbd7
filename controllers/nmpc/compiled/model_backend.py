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
from .model_loops import _F64, StackedLoops, f64

if TYPE_CHECKING:
    from ..model.derivatives import CompiledModel

__all__ = ["ModelKernels", "f64", "generator_digest"]


#: ``linearize``'s tape above this size is one block split into views (see ``_tape``)
_TAPE_BLOCK_BYTES = 64 * 1024


_GEN_DIGEST: list[str] = []
_CALLEES_DIGEST: list[str] = []

#: the C entry points of a generated module (driver_source), by the name callers use
_ENTRY_POINTS = {"merit": "merit_entry", "shift": "shift_entry", "rollout": "rollout_entry"}


def _callees_digest() -> str:
    """Hash of the sources the generated drivers compile in: the gradient kernel and the
    address intrinsics of the merit entry point."""
    if not _CALLEES_DIGEST:
        here = Path(__file__).parent
        text = (here / "gradient_kernels.py").read_bytes() + (here / "addresses.py").read_bytes()
        _CALLEES_DIGEST.append(hashlib.sha256(text).hexdigest()[:20])
    return _CALLEES_DIGEST[0]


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


class ModelKernels(StackedLoops):
    """The compiled kernels of one model, built on first use (see :meth:`module`).

    The drivers of a whole trajectory (:meth:`linearize`, :meth:`merit`,
    :meth:`rollout`) and the input checks are here; the stacked per-kernel loops
    (``stage_values``, ``state_values``, ... ) come from
    :class:`~.model_loops.StackedLoops`.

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
        self._lin_plans: dict[int, Any] = {}  # allocation plans of linearize by N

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

    def built(self) -> Any:
        """The module of compiled kernels when it is built and the compiled path is on,
        else None -- without counting an evaluation towards ``jit_after`` (the callers
        that then evaluate through :meth:`module` count it there).

        Returns
        -------
        module or None
            O(1).
        """
        return self.mod if self.mod is not None and switch.enabled() else None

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
                                     _callees_digest()))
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
        key.update(_callees_digest().encode())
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
        linearisation, merit, rollout and shift drivers, and the stacked loops of the
        constraint values and the shift (the start of an ActiveSetSQP step, the terminal
        co-state); the state-constraint loops only for a model with state constraints
        (ncs > 0: the solvers call them only then, measured on the pendulum MPC).  The
        other loops and the stand-alone Runge-Kutta drivers (``CompiledModel.stage_first``
        etc.) compile at their first call."""
        m = self.model
        nx, nu, nc, ncs = m.nx, m.nu, m.nc, m.ncs
        X, U = np.zeros((2, nx)), np.zeros((1, nu))
        with np.errstate(all="ignore"):
            lin = self.linearize(mod, X, U, np.zeros((2, nx)), np.zeros((1, nc)),
                                 np.zeros((2, ncs)))
            lin[-1]()
            self.merit(mod, X, U, np.zeros(nx))
            self.rollout(mod, np.zeros(nx), U)
            self.shift_values(mod, X.copy(), U)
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
            States (N+1, nx) and inputs (N, nu).
        lam, mu, mub
            Co-states (N+1, nx), multipliers (N, nc) and (N+1, ncs); all five as
            :meth:`ready` asks (the caller converts with :func:`f64` otherwise).

        Returns
        -------
        tuple
            ``(F, L, C, fx, fu, Lx, Lu, Cx, Cu, Cb, Cbx, Phix, Sxx_N, Hu, hx, defect,
            scal, hessians)``: the fields of
            :class:`~controllers.nmpc.problem.Linearization` (fresh C-contiguous
            float64 arrays), ``scal = (Phi, J, sum|defect|, sum max(C, 0),
            sum_{k>=1} max(C-bar, 0))`` (floats) and ``hessians()`` returning
            (Hxx, Hxu, Huu) of the Hamiltonian with :math:`\bar\mu^T\bar C_{xx}` added
            at k >= 1 (for a Runge-Kutta model the reverse sweep ``rk_second`` runs when
            it is called, on the tape: private copies of the inputs).  Cost O(N): one
            driver call (``lin_first`` / ``lin_full`` of
            :func:`~.model_kernels.eval_source`) and 16 array allocations (19 for a
            discrete model; plus the tape's eight, or one block of them, for a
            Runge-Kutta model).
        """
        plan = self._lin_plans.get(u.shape[0])
        if plan is None:
            plan = self._lin_plan(u.shape[0])
        shapes, tape_shapes, hshapes = plan
        z = np.zeros
        (sF, sL, sC, sFX, sFU, sLx, sLu, sCx, sCu, sCb, sCbx, sPx, sSxx, sHu, shx,
         sdef) = shapes
        out = (z(sF), z(sL), z(sC), z(sFX), z(sFU), z(sLx), z(sLu), z(sCx), z(sCu),
               z(sCb), z(sCbx), z(sPx), z(sSxx), z(sHu), z(shx), z(sdef))
        if tape_shapes is None:  # discrete dynamics: the Hessians in the same call
            H = (z(hshapes[0]), z(hshapes[1]), z(hshapes[2]))
            scal = mod.lin_full(x, u, lam, mu, mub, *out, *H)

            def hessians() -> tuple[np.ndarray, ...]:
                return H
        else:
            tape = self._tape(tape_shapes)
            scal = mod.lin_first(x, u, lam, mu, mub, *out, *tape)
            N, ncs = u.shape[0], self.model.ncs

            def hessians() -> tuple[np.ndarray, ...]:
                Y, DY, GX, G, XC, UC, LC, MC = tape
                H = (z(hshapes[0]), z(hshapes[1]), z(hshapes[2]))
                mod.rk_second(XC, UC, Y, DY, GX, LC, MC, *H)
                if ncs:  # (G = 0 without state constraints)
                    H[0][1:] += G[1:N]
                return H
        return (*out, scal, hessians)

    def _lin_plan(self, N: int) -> tuple[Any, ...]:
        """The allocation plan of :meth:`linearize` at horizon N (computed once per N):
        the shapes of the 16 output arrays in the order of the driver's arguments, the
        tape's layout (None for a discrete model, which has no tape; see :meth:`_tape`)
        and the shapes of the three Hessians."""
        m = self.model
        nx, nu, nc, ncs = m.nx, m.nu, m.nc, m.ncs
        shapes = ((N, nx), (N,), (N, nc), (N, nx, nx), (N, nx, nu), (N, nx), (N, nu),
                  (N, nc, nx), (N, nc, nu), (N + 1, ncs), (N + 1, ncs, nx), (nx,),
                  (nx, nx), (N, nu), (N + 1, nx), (N, nx))
        tape: Any = None
        if m.integrator is not None:
            rows = m.substeps * len(m.tableau[1]) * N
            dims = ((rows, nx), (rows, nx, nx + nu), (rows, nx, nx), (N + 1, nx, nx),
                    (N, nx), (N, nu), (N, nx), (N, nc))
            spans, a = [], 0
            for d in dims:
                n = int(np.prod(d))
                spans.append((a, a + n, d))
                a += n
            # small tapes as eight arrays (eight allocations cost less than one block
            # and eight views: ~1.6 against ~4.9 us at N = 20), large ones as one block
            tape = dims if 8 * a <= _TAPE_BLOCK_BYTES else (a, tuple(spans))
        plan = (shapes, tape, ((N, nx, nx), (N, nx, nu), (N, nu, nu)))
        self._lin_plans[N] = plan
        return plan

    @staticmethod
    def _tape(layout: Any) -> tuple[np.ndarray, ...]:
        """Zeroed tape of ``lin_first``: stage points, their Jacobians, the ODE Jacobians,
        the Hessians of mubar^T C-bar, private copies of x(k), u(k), lambda(k+1), mu(k).
        Eight arrays when small; above ``_TAPE_BLOCK_BYTES`` views of one block (at
        N = 1000 eight fresh arrays per call made the C allocator hand 2 MB back to the
        system and fault it in again at every call, 512 page faults, 2.5x the time).
        The same numba types either way (C-contiguous float64 arrays)."""
        z = np.zeros
        if type(layout[0]) is tuple:
            a, b, c, d, e, f, g, h = layout
            return (z(a), z(b), z(c), z(d), z(e), z(f), z(g), z(h))
        block = z(layout[0])
        return tuple(block[a:b].reshape(d) for a, b, d in layout[1])

    def merit(self, mod: Any, x: np.ndarray, u: np.ndarray, x0: np.ndarray
              ) -> tuple[float, float]:
        r"""The two parts of the :math:`\ell_1` merit function at a trajectory, one call.

        Parameters
        ----------
        mod
            The kernel module (from :meth:`module`).
        x, u
            States (N+1, nx) and inputs (N, nu), as :meth:`ready_pair` asks (the caller
            converts with :func:`f64` otherwise).
        x0
            The initial state (nx,).

        Returns
        -------
        tuple
            :math:`(J, \|x(0) - x_0\|_1 + \sum_k \|f(x_k, u_k) - x_{k+1}\|_1
            + \sum_k \|\max(C_k, 0)\|_1 + \sum_{k\ge1} \|\max(\bar C_k, 0)\|_1)`
            as floats (possibly non-finite).  Cost O(N): the rollout of the dynamics
            and the cost and constraint values in one driver call that returns the two
            numbers, no derivatives.
        """
        J, viol = mod.merit(x, u, f64(x0))
        return J, viol

    @staticmethod
    def entry_address(mod: Any, entry: str) -> int:
        """The address of one of the module's C entry points, for the engine kernels that
        call it (:mod:`.addresses`).

        Parameters
        ----------
        mod
            The kernel module (from :meth:`module` or :meth:`built`).
        entry
            ``"merit"``, ``"shift"`` or ``"rollout"``: ``merit_entry``, ``shift_entry``
            or ``rollout_entry`` of :mod:`.driver_source` (the drivers of
            :meth:`merit`, :meth:`shift_values` and :meth:`rollout`).

        Returns
        -------
        int
            A function address, valid in this process only.  O(1).
        """
        return int(getattr(mod, _ENTRY_POINTS[entry]).address)

    def rollout(self, mod: Any, x0: np.ndarray, U: np.ndarray) -> np.ndarray:
        r"""Compiled ``CompiledModel.rollout``: :math:`x(0) = x_0,\ x(k+1) = f(x(k), u(k))`.

        Parameters
        ----------
        mod
            The kernel module (from :meth:`module`).
        x0
            Initial state (nx,), as :func:`f64` returns it.
        U
            Inputs (K, nu), as :meth:`ready_rows` asks (the caller converts with
            :func:`f64` otherwise).

        Returns
        -------
        numpy.ndarray
            States (K+1, nx), fresh.  Cost O(K): one driver call (``rollout`` of
            :mod:`.driver_source`), K (times RK stages and sub-steps) point-kernel
            evaluations of f, one allocation.
        """
        X = np.zeros((U.shape[0] + 1, self.model.nx))
        mod.rollout(x0, U, X)
        return X

    def shift_values(self, mod: Any, X: np.ndarray, U: np.ndarray
                     ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        r"""Compiled ``CompiledModel.shift_values``: the new last state of a shifted
        trajectory and the values along it, one call.

        Parameters
        ----------
        mod
            The kernel module (from :meth:`module`).
        X, U
            States (N+1, nx) and inputs (N, nu), as :meth:`ready_pair` asks; X[N] is
            written.

        Returns
        -------
        tuple
            :math:`(\Phi_x(x(N)))` (nx,), C (N, nc), :math:`\bar C` (N+1, ncs)), fresh.
            Cost O(N): one driver call (``shift_tail`` of :mod:`.driver_source`) and three
            allocations, instead of the four model calls of the stacked loops.
        """
        m = self.model
        N = U.shape[0]
        phix, Cv, Cb = np.zeros(m.nx), np.zeros((N, m.nc)), np.zeros((N + 1, m.ncs))
        mod.shift_tail(X, U, phix, Cv, Cb)
        return phix, Cv, Cb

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
            shapes = self._trajectory_shapes(N)
        for a, shape in zip((x, u, *more), shapes, strict=False):
            if type(a) is not np.ndarray or a.dtype.char != "d" or a.shape != shape:
                return False
        return True

    def ready(self, N: int, x: Any, u: Any, lam: Any, mu: Any, mub: Any) -> bool:
        """True when the five arrays of a linearisation can go to the driver as they are:
        each an ``numpy.ndarray`` of native float64, C-contiguous, aligned and writeable
        (``flags.carray``: what :func:`f64` would return without a copy), of the shape
        :meth:`trajectory` asks for.

        Parameters
        ----------
        N
            Horizon length.
        x, u, lam, mu, mub
            States (N+1, nx), inputs (N, nu), co-states (N+1, nx), multipliers (N, nc)
            and (N+1, ncs).

        Returns
        -------
        bool
            Whether all five pass; False sends the caller to :meth:`trajectory` and
            :func:`f64` (the same verdict on shapes and dtype char, with copies where
            needed).  O(1): the checks of :meth:`trajectory` and :func:`f64` in one
            expression (~1 us less than the two, measured at N = 20, issue 18).
        """
        shapes = self._shapes.get(N)
        if shapes is None:
            shapes = self._trajectory_shapes(N)
        nd, d = np.ndarray, _F64
        return (type(x) is nd and type(u) is nd and type(lam) is nd and type(mu) is nd
                and type(mub) is nd
                and (x.shape, u.shape, lam.shape, mu.shape, mub.shape) == shapes
                and x.dtype is d and u.dtype is d and lam.dtype is d and mu.dtype is d
                and mub.dtype is d and x.flags.carray and u.flags.carray
                and lam.flags.carray and mu.flags.carray and mub.flags.carray)

    @staticmethod
    def ready_rows(X: Any, width: int, U: Any = None, width_u: int = 0) -> bool:
        """True when a stacked ``X`` (K, width) -- and ``U`` (K, width_u) when given -- can
        go to a compiled loop as it is: :meth:`stacked`'s verdict for C-contiguous,
        aligned, writeable native float64 arrays (``flags.carray``), for which
        :func:`f64` would make no copy.

        Parameters
        ----------
        X
            Stacked states (K, width).
        width
            Its row width.
        U
            Optional stacked inputs (K, width_u) with the same K.
        width_u
            Their row width.

        Returns
        -------
        bool
            Whether all checks pass (False: the caller takes :meth:`stacked` and
            :func:`f64`); O(1).
        """
        nd, d = np.ndarray, _F64
        if (type(X) is not nd or X.dtype is not d or len(X.shape) != 2
                or X.shape[1] != width or not X.flags.carray):
            return False
        if U is None:
            return True
        return (type(U) is nd and U.dtype is d and U.shape == (X.shape[0], width_u)
                and U.flags.carray)

    def ready_pair(self, N: int, x: Any, u: Any) -> bool:
        """:meth:`ready` for the states (N+1, nx) and inputs (N, nu) alone.

        Parameters
        ----------
        N
            Horizon length.
        x, u
            States and inputs.

        Returns
        -------
        bool
            Whether both can go to a driver as they are; O(1).
        """
        shapes = self._shapes.get(N)
        if shapes is None:
            shapes = self._trajectory_shapes(N)
        nd, d = np.ndarray, _F64
        return (type(x) is nd and type(u) is nd and x.shape == shapes[0]
                and u.shape == shapes[1] and x.dtype is d and u.dtype is d
                and x.flags.carray and u.flags.carray)

    def _trajectory_shapes(self, N: int) -> tuple[tuple[int, int], ...]:
        m = self.model
        shapes = ((N + 1, m.nx), (N, m.nu), (N + 1, m.nx), (N, m.nc), (N + 1, m.ncs))
        self._shapes[N] = shapes
        return shapes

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
