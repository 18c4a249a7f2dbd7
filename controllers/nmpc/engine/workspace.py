"""Preallocated arrays of one solver's SQP loop and MPC step.

An MPC step writes its shifted start and the trial points of its line searches into
iterate-shaped buffers of a :class:`SQPWorkspace` instead of allocating seven arrays per
trial; the neighboring-extremal correction writes its rollout into the workspace too and
reuses the contiguous copies of the previous factorisation's arrays across the steps that
keep it.  The workspace belongs to one solver (``ActiveSetSQP._workspace``) and one set of
problem dimensions; it is rebuilt when they change.

Buffer rule: a buffer handed out by :meth:`SQPWorkspace.free_slot` shares no array with
the iterates named busy (the current iterate and the stored solution of the last run), so
writing it never changes a live iterate.  The result of a run (:class:`NMPCResult`) always
holds its own copies.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .iterate import Iterate

__all__ = ["SQPWorkspace", "NEArguments"]

_F64 = np.dtype(np.float64)  # (native byte order)

#: iterate buffers: the shifted start and the line search's trial points, each chosen so
#: as not to share arrays with the current iterate or the stored solution (at most two)
_SLOTS = 4


@dataclass(slots=True)
class NEArguments:
    """The previous factorisation's arrays as the NE-correction kernel takes them.

    Built once per factorisation at the start of an MPC step and only read after (a
    slotted, not a frozen, dataclass: a frozen one's ``__init__`` costs ~2 us more per
    step, measured).

    Attributes
    ----------
    fac
        The factorisation they were taken from (kept: its identity keys the cache).
    fx, fu, K, Sa, S_N, Cx, Cu, Cbx
        C-contiguous float64 arrays (the factorisation's own when they are, else copies)
        of its QP Jacobians, gains K*(k), :math:`S_a(k)` flattened by rows
        (``Sa[k, i (nx+1) + j]``), S(N) and constraint Jacobians.  From a compiled run,
        K and Sa are its buffers [K*(k) k(k)] (N, nu, nx+1) and SB (N+1, width) as they
        are, which the kernel reads in place (``ne_kernels.ne_correction``).
    """

    fac: Any
    fx: np.ndarray
    fu: np.ndarray
    K: np.ndarray
    Sa: np.ndarray
    S_N: np.ndarray
    Cx: np.ndarray
    Cu: np.ndarray
    Cbx: np.ndarray

    @classmethod
    def of(cls, fac: Any) -> NEArguments:
        """The arguments of ``fac``.

        Parameters
        ----------
        fac
            A factorisation (``data.fx``, ``data.fu``, ``K``, ``Sa``, ``S_N``,
            ``data.Cx``, ``data.Cu``, ``data.Cbx``, ``backend``).

        Returns
        -------
        NEArguments
            O(1) when the arrays are contiguous float64 (a compiled run's K and
            :math:`S_a` are read from its buffers), else one copy of each.
        """
        def f(a: np.ndarray) -> np.ndarray:  # (~0.2 us less than ascontiguousarray's check)
            if a.dtype is _F64 and a.flags.c_contiguous:
                return a
            return np.ascontiguousarray(a, dtype=np.float64)

        d = fac.data
        be = fac.backend
        if be is not None:
            # the compiled run's buffers themselves, which the views K = KA[:, :, :nx] and
            # S_a = SB[:N, :(nx+1)^2] (strided: a copy each) come from
            return cls(fac, f(d.fx), f(d.fu), be.KA, be.SB, f(fac.S_N), f(d.Cx), f(d.Cu),
                       f(d.Cbx))
        Sa = f(fac.Sa)
        return cls(fac, f(d.fx), f(d.fu), f(fac.K), Sa.reshape(Sa.shape[0], -1), f(fac.S_N),
                   f(d.Cx), f(d.Cu), f(d.Cbx))


@dataclass(eq=False)
class SQPWorkspace:
    """Buffers of one solver for problems of one set of dimensions.

    Attributes
    ----------
    dims
        (N, nx, nu, nc, ncs) of the problem the buffers fit.
    slots
        Iterate-shaped buffers (x (N+1, nx), u (N, nu), λ (N+1, nx), μ (N, nc),
        μ̄ (N+1, ncs), working sets of the multipliers' shapes): the shifted start of a
        step and the trial points of the line search are written here.
    ne_dx, ne_du
        The NE rollout δx (N+1, nx) and δu (N, nu) of the step's correction.
    ne_dx0
        δx(0) = x0 - x̂(0), (nx,).
    no_c, no_cb
        Empty constraint values (N, 0) and (N+1, 0) for problems without C or C̄.
    shift_values
        Φ_x(x(N)) (nx,), C (N, nc) and C̄ (N+1, ncs) of a shifted start whose model
        evaluations the NE kernel makes (``ne_correction``'s ``entry``); read by nothing
        after that call.
    ne_args
        The cached :class:`NEArguments` of the last factorisation used (None at first).
    slot_ids
        The ids of each slot's seven arrays (set at construction; the slots never rebind
        them), the busy test of :meth:`free_slot`.
    slot_of
        The same ids mapped to their slot's index (the test in one dictionary lookup per
        array; a slot's arrays stay alive with the workspace, so no other live array has
        one of these ids).
    shapes
        The seven arrays' shapes of a slot (the test of :meth:`fits`).
    """

    dims: tuple[int, int, int, int, int]
    slots: tuple[Iterate, ...]
    ne_dx: np.ndarray
    ne_du: np.ndarray
    ne_dx0: np.ndarray
    no_c: np.ndarray
    no_cb: np.ndarray
    shift_values: tuple[np.ndarray, np.ndarray, np.ndarray]
    ne_args: NEArguments | None = field(default=None)
    slot_ids: tuple[frozenset[int], ...] = field(init=False, repr=False)
    slot_of: dict[int, int] = field(init=False, repr=False)
    shapes: tuple[tuple[int, ...], ...] = field(init=False, repr=False)

    def __post_init__(self) -> None:
        """Record the ids of every slot's arrays (the slots never rebind them)."""
        self.slot_ids = tuple(frozenset(map(id, _arrays(s))) for s in self.slots)
        self.slot_of = {i: n for n, ids in enumerate(self.slot_ids) for i in ids}
        self.shapes = tuple(a.shape for a in _arrays(self.slots[0]))

    @classmethod
    def for_dims(cls, N: int, nx: int, nu: int, nc: int, ncs: int) -> SQPWorkspace:
        """Allocate the buffers for horizon N and the given dimensions.

        Parameters
        ----------
        N, nx, nu, nc, ncs
            Horizon, states, inputs, mixed and state constraints per stage.

        Returns
        -------
        SQPWorkspace
            Memory O(N (nx + nu + nc + ncs)).
        """
        def slot() -> Iterate:
            return Iterate(np.zeros((N + 1, nx)), np.zeros((N, nu)), np.zeros((N + 1, nx)),
                           np.zeros((N, nc)), np.zeros((N + 1, ncs)),
                           np.zeros((N, nc), bool), np.zeros((N + 1, ncs), bool))

        return cls((N, nx, nu, nc, ncs), tuple(slot() for _ in range(_SLOTS)),
                   np.empty((N + 1, nx)), np.empty((N, nu)), np.empty(nx),
                   np.zeros((N, 0)), np.zeros((N + 1, 0)),
                   (np.zeros(nx), np.zeros((N, nc)), np.zeros((N + 1, ncs))))

    def free_slot(self, busy: Iterate | None, stored: Iterate | None) -> Iterate:
        """A buffer that shares no array with ``busy`` or ``stored``.

        Parameters
        ----------
        busy
            The current iterate (or None).
        stored
            The stored solution of the last run (or None).

        Returns
        -------
        Iterate
            A new :class:`Iterate` over the buffer's arrays (rebinding its fields leaves
            the buffer intact).  O(1): at most fourteen dictionary lookups.
        """
        get = self.slot_of.get
        taken: set[int | None] = set()
        for it in (busy, stored):
            if it is not None:  # (an array of no slot maps to None)
                taken.update((get(id(it.x)), get(id(it.u)), get(id(it.lam)), get(id(it.mu)),
                              get(id(it.mub)), get(id(it.Wc)), get(id(it.Wb))))
        for n, s in enumerate(self.slots):
            if n not in taken:
                return Iterate(s.x, s.u, s.lam, s.mu, s.mub, s.Wc, s.Wb)
        raise AssertionError("SQPWorkspace: no free buffer")  # pragma: no cover

    def fits(self, it: Iterate) -> bool:
        """Whether ``it`` has the shapes of the buffers (else the caller allocates).

        Parameters
        ----------
        it
            An iterate.

        Returns
        -------
        bool
            True when every one of its seven arrays has its buffer's shape; O(1).
        """
        return (it.x.shape, it.u.shape, it.lam.shape, it.mu.shape, it.mub.shape,
                it.Wc.shape, it.Wb.shape) == self.shapes

    def ne_arguments(self, fac: Any) -> NEArguments:
        """The :class:`NEArguments` of ``fac``, cached while ``fac`` stays the same object.

        Parameters
        ----------
        fac
            The previous solve's factorisation.

        Returns
        -------
        NEArguments
            O(1) on a cache hit (the steps that solved no QP keep the factorisation).
        """
        args = self.ne_args
        if args is None or args.fac is not fac:
            args = self.ne_args = NEArguments.of(fac)
        return args


def _arrays(it: Iterate) -> tuple[np.ndarray, ...]:
    """The seven arrays of an iterate."""
    return (it.x, it.u, it.lam, it.mu, it.mub, it.Wc, it.Wb)
