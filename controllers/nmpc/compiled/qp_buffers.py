r"""The arrays a solved QP of :func:`~controllers.nmpc.compiled.qp.compiled_exchange`
keeps, reused by a later QP of the same thread once nothing refers to them any more.

A QP's result (its :class:`~controllers.nmpc.engine.factorization.Factorization` and
:class:`~controllers.nmpc.engine.factorization.StepSolution`) holds some 25 arrays: the
stage blocks (:class:`~controllers.nmpc.engine.recursion.StageBlocks`), the buffers of
the backward and forward runs (:func:`~controllers.nmpc.compiled.recursion.stage_buffers`),
the back-propagation buffers (:class:`~.back_propagation.BackPropagation`) and
:math:`\delta x, \delta u, \delta\lambda, \delta\mu, \delta\bar\mu`.  Allocating them
costs about as much Python time per QP as the stage kernels' arithmetic at N = 20.  An
SQP iteration drops most results at once (only the last factorisation of an MPC step
is kept for the next one), so :class:`QPBuffers` keeps a few sets per thread and hands
one out again when no object outside the set refers to any of its arrays -- decided by
reference counts (:meth:`QPBuffers.unused`): every holder of an array, of a view of it
(a NumPy view refers to the array that owns the memory), of a buffer export of it or of
one of the set's objects counts.  A set still referred to anywhere is never reused, so
a result a caller keeps never changes; when every kept set is in use a new one is made.

The arrays are the same as freshly allocated ones for the kernels: those that
:func:`~controllers.nmpc.compiled.recursion.stage_buffers` leaves uninitialised are
written before they are read, and the zero-initialised back-propagation buffers are
zeroed again on reuse.

Cost: O(number of arrays) reference-count lookups per QP (about 1 µs), instead of ~25
allocations and three dataclass constructions.
"""

from __future__ import annotations

import sys
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..engine.factorization import TerminalRows
from ..engine.recursion import StageBlocks
from .back_propagation import BackPropagation
from .recursion import stage_buffers

__all__ = ["QPBuffers", "take", "EMPTY", "EMPTY_2D", "EMPTY_IDX"]

#: how many sets one thread keeps per dimensions (the others are allocated per QP)
KEPT = 4

#: shared read-only empty arrays of the results (rows of stages without any)
EMPTY = np.zeros(0)
EMPTY_2D = np.zeros((0, 0))
EMPTY_IDX = np.zeros(0, np.intp)
for _a in (EMPTY, EMPTY_2D, EMPTY_IDX):
    _a.flags.writeable = False
_NO_ROWS: dict[int, np.ndarray] = {}


def _no_rows(nx: int) -> np.ndarray:
    """A shared read-only (0, nx) array: the rows of a stage without any."""
    rows = _NO_ROWS.get(nx)
    if rows is None:
        rows = np.zeros((0, nx))
        rows.flags.writeable = False
        _NO_ROWS[nx] = rows
    return rows


@dataclass(eq=False)
class QPBuffers:
    r"""One QP's stage blocks, stage buffers, back-propagation buffers and solution.

    Attributes
    ----------
    blocks
        The stage blocks' arrays (filled by the ``prepare`` kernel).
    stages
        ``(S_N, s_N, SB, KA, Zuu, tau, pd, kind, R, rowidx)`` of
        :func:`~controllers.nmpc.compiled.recursion.stage_buffers`.
    gains
        The views :math:`K^*` = ``KA[:, :, :nx]``, k = ``KA[:, :, nx]`` and
        :math:`S_a` = ``SB[:N, :(nx+1)^2]`` as (N, nx+1, nx+1) that a Factorization
        holds.
    solution
        ``(dx, du, dlam, dmu, dmub)``, uninitialised.
    bp
        Zeroed back-propagation buffers, or None (a problem that starts on the shared
        idle ones); views of the two arrays ``bp_blocks`` (float64 and int64), so that
        a reset is two ``fill`` calls.
    bp_blocks
        The arrays that own the memory of ``bp`` (empty without ``bp``).
    no_rows
        The terminal stage without working rows on this set's S(N) and s(N) (frozen,
        shared read-only empty arrays): the result's ``terminal`` when N has no rows.
    held
        Every object above (the arrays and the buffer objects), K*'s view first.
    unused_counts
        The reference counts of ``held`` while only this set refers to them (CPython's
        counts, :func:`sys.getrefcount`).
    written
        Whether a kernel may have written ``bp`` since it was last zeroed (set by the
        caller; :meth:`reset` zeroes only then).
    """

    blocks: StageBlocks
    stages: tuple[np.ndarray, ...]
    gains: tuple[np.ndarray, np.ndarray, np.ndarray]
    solution: tuple[np.ndarray, ...]
    bp: BackPropagation | None
    bp_blocks: tuple[np.ndarray, ...]
    no_rows: TerminalRows
    held: tuple[Any, ...]
    unused_counts: list[int] = field(default_factory=list)
    written: bool = False

    @classmethod
    def allocate(cls, N: int, nx: int, nu: int, nc: int, ncs: int, full: bool
                 ) -> QPBuffers:
        """A new set for these dimensions.

        Parameters
        ----------
        N : int
            Horizon.
        nx, nu, nc, ncs : int
            State, input, mixed-row and state-row dimensions.
        full : bool
            Allocate back-propagation buffers (else ``bp`` is None).

        Returns
        -------
        QPBuffers
            Stage blocks and the solution uninitialised, back-propagation buffers
            zero; O(N (n + m)(nc + ncs + n + m)) of allocation.
        """
        n1 = nx + 1
        nz = n1 + nu
        blocks = StageBlocks(np.empty((N, n1, nz)), np.empty((N, nz, nz)),
                             np.empty((N, nc, nz)), np.empty((N, ncs, nz)), True)
        stages = stage_buffers(N, nx, nu)
        SB, KA = stages[2], stages[3]
        gains = (KA[:, :, :nx], KA[:, :, nx], SB[:N, : n1 * n1].reshape(N, n1, n1))
        solution = (np.empty((N + 1, nx)), np.empty((N, nu)), np.empty((N + 1, nx)),
                    np.empty((N, nc)), np.empty((N + 1, ncs)))
        no_rows = TerminalRows(stages[0], stages[1], _no_rows(nx), EMPTY, EMPTY_2D,
                               EMPTY_IDX)
        held: tuple[Any, ...] = (gains[0], blocks, blocks.Ga, blocks.Ha, blocks.Ca,
                                 blocks.Cba, *stages, gains[1], gains[2], *solution, no_rows)
        if not full:
            return cls(blocks, stages, gains, solution, None, (), no_rows, held)
        bp, bp_blocks = _back_propagation_in_blocks(N, nx, nu, nc, ncs)
        held += (bp, bp.BPF, bp.BPG, bp.CH, bp.BPI, bp.status, bp.worst, *bp_blocks)
        return cls(blocks, stages, gains, solution, bp, bp_blocks, no_rows, held)

    def _counts(self) -> list[int]:
        return list(map(sys.getrefcount, self.held))

    def record_unused(self) -> None:
        """Take the present reference counts as those of an unused set (called once,
        right after :meth:`allocate`, while nothing else refers to the set).

        Returns
        -------
        None
            O(number of arrays).
        """
        self.unused_counts = self._counts()

    def unused(self) -> bool:
        """True when no object outside this set refers to any of its arrays or objects.

        Returns
        -------
        bool
            O(number of arrays): one reference-count lookup per held object.
        """
        # (first K*'s view alone: every result that keeps its factorisation holds it)
        if sys.getrefcount(self.gains[0]) != self.unused_counts[0]:
            return False
        return self._counts() == self.unused_counts

    def reset(self) -> None:
        """Zero the back-propagation buffers again when ``written`` (the state of a new
        set).

        Returns
        -------
        None
            O(N pmax (n + m)).
        """
        if self.written:
            for a in self.bp_blocks:
                a.fill(0)
            self.written = False


def _back_propagation_in_blocks(N: int, nx: int, nu: int, nc: int, ncs: int
                                ) -> tuple[BackPropagation, tuple[np.ndarray, np.ndarray]]:
    """Zero back-propagation buffers of :meth:`BackPropagation.allocate`'s shapes as
    views of one float64 and one int64 array (returned with them)."""
    float_shapes, int_shapes = BackPropagation.shapes(N, nx, nu, nc, ncs)
    floats, (BPF, BPG, CH, worst) = _views_of_one_block(float_shapes, np.float64)
    ints, (BPI, status) = _views_of_one_block(int_shapes, np.int64)
    return BackPropagation(BPF, BPG, CH, BPI, status, worst), (floats, ints)


def _views_of_one_block(shapes: tuple[tuple[int, ...], ...], dtype: Any
                        ) -> tuple[np.ndarray, list[np.ndarray]]:
    """One zeroed array of ``dtype`` and its consecutive views of ``shapes``."""
    sizes = [int(np.prod(sh)) for sh in shapes]
    block = np.zeros(sum(sizes), dtype)
    views = []
    start = 0
    for sh, size in zip(shapes, sizes, strict=True):
        views.append(block[start : start + size].reshape(sh))
        start += size
    return block, views


def take(pool: list[QPBuffers], dims: tuple[int, int, int, int, int], full: bool
         ) -> QPBuffers:
    """An unused set of ``pool`` (reset), else a new one (kept when the pool has room);
    the set taken moves to the end of ``pool``.

    Parameters
    ----------
    pool
        The thread's sets of these dimensions (changed in place).
    dims
        (N, nx, nu, nc, ncs).
    full
        Whether the sets carry back-propagation buffers (the same for all QPs of these
        dimensions).

    Returns
    -------
    QPBuffers
        A set no result refers to; O(len(pool) * number of arrays).
    """
    for i, buf in enumerate(pool):
        if buf.unused():
            buf.reset()
            # least recently taken first: the set of the QP just before is often still
            # referred to (an SQP iteration holds its last outcome while it solves the next)
            pool.append(pool.pop(i))
            return buf
    buf = QPBuffers.allocate(*dims, full)
    if len(pool) < KEPT:
        buf.record_unused()
        pool.append(buf)
    return buf
