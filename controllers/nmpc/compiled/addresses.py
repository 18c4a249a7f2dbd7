r"""Calls from the engine's compiled kernels into a model's generated code, by address.

The engine kernels (:mod:`.step_kernels`, :mod:`.qp_kernels`, ...) are compiled once per
machine, whatever the model; a model's drivers (:mod:`.driver_source`) are generated and
compiled per model.  For a compiled kernel to run a model evaluation inside its own loop
-- the step of issue 18's design, in which an SQP iteration is one call from Python --
it must call the model's code without being compiled per model.  The ways numba offers
were measured (a driver calling a 2-state merit function, 2-core machine):

* a model dispatcher passed as an argument is a *type* of its own: the kernel compiles
  again for every model (and ~7 us of dispatch per call);
* a dispatcher or a wrapper-address object passed as a first-class function
  (``types.FunctionType``) keeps one compiled kernel, cached, but boxing the argument
  costs 33-50 us per call; as a global constant of a per-model function its address is
  baked into the code, which then cannot be cached (the note in :mod:`.driver_source`);
* a C entry point of the model (``numba.cfunc``, cached with the model's module) whose
  address the kernel receives as a plain ``int64`` and calls through
  :func:`call_entry`: one cached kernel for every model, no per-call boxing (a merit
  evaluation through the address takes 1.20 us against 1.13 us called directly from
  Python), and the entry point compiles in ~0.2 s per model because it reuses the
  driver's compiled signature.

The last is what this module provides: :func:`float_pointer` turns an address into a
typed pointer for ``numba.carray`` (inside the generated entry points), and
:func:`call_entry` calls a model's entry point (``merit_entry``, ``shift_entry``,
``rollout_entry`` of :mod:`.driver_source`) with the addresses of C-contiguous float64
arrays and their dimensions.  The entry point checks the dimensions it is given against
its model's; an address is only valid in the process that took it
(``ModelKernels.entry_address``), which is why it is an argument and never a constant.
Safety rests on the callers: a kernel passes only addresses of arrays it holds, of the
shapes it passes with them
(``step_kernels.full_step_merit``, ``step_kernels.rollout_merits`` and
``ne_kernels.ne_correction`` check shapes and contiguity first).

Cost: one indirect call; no allocation.
"""

from __future__ import annotations

from typing import Any

from . import numba as _numba

_nb: Any = _numba()

__all__ = ["float_pointer", "call_entry", "MERIT_ENTRY_SIGNATURE", "SHIFT_ENTRY_SIGNATURE",
           "ROLLOUT_ENTRY_SIGNATURE"]

#: the C signature of a model's merit entry point: (address of X (N+1, nx), of U (N, nu),
#: of x0 (nx,), N, nx, nu, address of the output (2,)) -> 0, or -1 when nx or nu is not
#: the model's (nothing is read or written then)
MERIT_ENTRY_SIGNATURE = "int64(int64, int64, int64, int64, int64, int64, int64)"

#: the C signature of a model's shift entry point (the evaluations of a shifted start):
#: (addresses of X (N+1, nx), U (N, nu), Φ_x (nx,), C (N, nc), C̄ (N+1, ncs), then N,
#: nx, nu, nc, ncs) -> 0, or -1 when a dimension is not the model's
SHIFT_ENTRY_SIGNATURE = ("int64(int64, int64, int64, int64, int64, int64, int64, int64, "
                         "int64, int64)")

#: the C signature of a model's rollout entry point: (addresses of x0 (nx,), U (N, nu),
#: X (N+1, nx), then N, nx, nu) -> 0 (X holds x(0) = x0, x(k+1) = f(x(k), u(k))), or -1
#: when nx or nu is not the model's
ROLLOUT_ENTRY_SIGNATURE = "int64(int64, int64, int64, int64, int64, int64)"


def _float_pointer_intrinsic(typingctx: Any, address: Any) -> Any:
    """An int64 address as a float64 pointer, for ``numba.carray`` (compiled code only).

    Parameters
    ----------
    typingctx
        numba's typing context (numba passes it; the call is ``float_pointer(address)``).
    address : int64
        The address of the first float64 of a C-contiguous array.

    Returns
    -------
    CPointer(float64)
        The same address, typed (an LLVM ``inttoptr``; no check, no cost).
    """
    types = _nb.types
    pointer = types.CPointer(types.float64)

    def codegen(context: Any, builder: Any, signature: Any, args: Any) -> Any:
        return builder.inttoptr(args[0], context.get_value_type(pointer))

    return pointer(types.int64), codegen


def _call_entry_intrinsic(typingctx: Any, entry: Any, args: Any) -> Any:
    """Call a model's entry point by its address (compiled code only).

    Parameters
    ----------
    typingctx
        numba's typing context (numba passes it; the call is ``call_entry(entry, args)``).
    entry : int64
        The address of one of the model's entry points (``merit_entry``, ``shift_entry``,
        ``rollout_entry`` of :mod:`.driver_source`; ``ModelKernels.entry_address``), in
        this process.
    args : tuple of 64-bit integers
        The entry point's arguments, in the order of its C signature
        (:data:`MERIT_ENTRY_SIGNATURE`, :data:`SHIFT_ENTRY_SIGNATURE`,
        :data:`ROLLOUT_ENTRY_SIGNATURE`): array addresses
        (``a.ctypes.data`` of C-contiguous float64 arrays) and dimensions.

    Returns
    -------
    int64
        The entry point's return value: 0, or -1 when the dimensions it is given are not
        its model's (nothing read or written).  One indirect call.
    """
    types = _nb.types
    if not (isinstance(args, types.BaseTuple) and all(
            isinstance(t, types.Integer) and t.bitwidth == 64 for t in args)):
        return None  # (a typing failure: only 64-bit integers are entry-point arguments)
    from llvmlite import ir

    count = len(args)  # (int64 and uintp, such as ``a.ctypes.data``, are both i64)

    def codegen(context: Any, builder: Any, sig: Any, values: Any) -> Any:
        word = ir.IntType(64)
        function = ir.FunctionType(word, [word] * count)
        target = builder.inttoptr(values[0], function.as_pointer())
        return builder.call(target, [builder.extract_value(values[1], i)
                                     for i in range(count)])

    return types.int64(types.int64, args), codegen


#: ``float_pointer(address)``: the int64 ``address`` as a float64 pointer (for
#: ``numba.carray``); only inside compiled code
float_pointer = _nb.extending.intrinsic(_float_pointer_intrinsic)

#: ``call_entry(entry, (a1, ..., an))``: call the entry point at the address ``entry``
#: with the int64 arguments a1..an (see the entry signatures); only inside compiled code
call_entry = _nb.extending.intrinsic(_call_entry_intrinsic)
