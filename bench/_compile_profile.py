"""Where a cold pendulum MPC's compile goes: CPU seconds per numba dispatcher and signature.

A development tool of issue 18 (not a bench row): run in a fresh interpreter with empty
caches, e.g.::

    NUMBA_CACHE_DIR=$(mktemp -d) ROBUSTSETS_CACHE_DIR=$(mktemp -d) \\
        PYTHONPATH=. python -m bench._compile_profile all

``mode``: ``engine`` (the warm-up child's program: the small built-in problem's solves),
``model`` (the caller's part of the warm-up: tracing and building the pendulum's model
kernels, one linearisation), ``all`` (everything in one process: the bench's "one
process" program).  It listens to numba's ``numba:compile`` events (one per dispatcher
and signature, nested when a kernel's typing compiles a callee) and ``numba:llvm_lock``
(the LLVM part), and prints per dispatcher and signature the inclusive and exclusive
CPU seconds (``time.process_time``), the exclusive LLVM seconds, then the dispatchers
with more than one signature.
"""

from __future__ import annotations

import json
import sys
import time
from collections import defaultdict
from typing import Any


class _Listener:
    """Inclusive/exclusive CPU seconds per (dispatcher, signature) and LLVM seconds."""

    def __init__(self) -> None:
        self.stack: list[list[Any]] = []  # [key, t0, child_seconds, llvm_seconds]
        self.incl: dict[str, float] = defaultdict(float)
        self.excl: dict[str, float] = defaultdict(float)
        self.llvm: dict[str, float] = defaultdict(float)
        self.count: dict[str, int] = defaultdict(int)
        self.parent: dict[str, str] = {}
        self.llvm_t0 = 0.0
        self.llvm_total = 0.0

    def on_compile(self, ev: Any) -> None:
        now = time.process_time()
        if ev.is_start:
            d = ev.data["dispatcher"]
            key = f"{d.py_func.__module__.rsplit('.', 1)[-1]}.{d.py_func.__name__}"
            sig = ", ".join(str(a) for a in ev.data["args"])
            name = f"{key}({sig})"
            if self.stack and name not in self.parent:
                self.parent[name] = self.stack[-1][0]
            self.stack.append([name, now, 0.0, 0.0])
        else:
            key, t0, child, llvm = self.stack.pop()
            total = now - t0
            self.incl[key] += total
            self.excl[key] += total - child
            self.llvm[key] += llvm
            self.count[key] += 1
            if self.stack:
                self.stack[-1][2] += total

    def on_llvm(self, ev: Any) -> None:
        now = time.process_time()
        if ev.is_start:
            self.llvm_t0 = now
        else:
            dt = now - self.llvm_t0
            self.llvm_total += dt
            if self.stack:
                self.stack[-1][3] += dt


def _install() -> _Listener:
    from numba.core import event

    rec = _Listener()

    class _L(event.Listener):
        def __init__(self, fn: Any) -> None:
            self.fn = fn

        def on_start(self, ev: Any) -> None:
            self.fn(ev)

        def on_end(self, ev: Any) -> None:
            self.fn(ev)

    event.register("numba:compile", _L(rec.on_compile))
    event.register("numba:llvm_lock", _L(rec.on_llvm))
    return rec


def _engine() -> None:
    from controllers.nmpc.compiled.warmup import _child_main

    _child_main()


def _model() -> None:
    from cases.inverted_pendulum import benchmark_ocp
    from controllers.nmpc.compiled.warmup import _build_model

    ocp = benchmark_ocp(20)
    _build_model(ocp)


def _all() -> None:
    from bench.nmpc_compile_bench import pendulum_mpc
    from cases.inverted_pendulum import benchmark_ocp

    ocp = benchmark_ocp(20)
    ocp.model.kernels.build()
    pendulum_mpc(ocp)


def main(mode: str, top: int = 40) -> None:
    """Run ``mode``'s program under the listener; print the table (and a JSON line)."""
    t0, c0 = time.perf_counter(), time.process_time()
    import numba  # noqa: F401  (the listener needs numba's event module)

    rec = _install()
    {"engine": _engine, "model": _model, "all": _all}[mode]()
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    rows = sorted(rec.excl, key=lambda k: -rec.excl[k])
    print(f"mode {mode}: wall {wall:.1f} s, CPU {cpu:.1f} s, compile exclusive sum "
          f"{sum(rec.excl.values()):.1f} s, LLVM {rec.llvm_total:.1f} s, "
          f"{len(rows)} signatures")
    print(f"{'excl s':>7} {'llvm s':>7} {'incl s':>7}  dispatcher(signature)")
    for k in rows[:top]:
        print(f"{rec.excl[k]:7.2f} {rec.llvm[k]:7.2f} {rec.incl[k]:7.2f}  {k[:150]}")
    by_disp: dict[str, list[str]] = defaultdict(list)
    for k in rows:
        by_disp[k.split("(", 1)[0]].append(k)
    multi = {d: v for d, v in by_disp.items() if len(v) > 1}
    print(f"dispatchers with more than one signature: {len(multi)}")
    for d, v in multi.items():
        print(f"  {d}: {len(v)}")
        for k in v:
            print(f"     {rec.excl[k]:6.2f} s  {k[len(d):][:200]}")
    print("RS_PROFILE " + json.dumps({"mode": mode, "wall": wall, "cpu": cpu,
                                      "excl": rec.excl, "llvm": rec.llvm,
                                      "incl": rec.incl, "parent": rec.parent}))


if __name__ == "__main__":
    main(sys.argv[1] if len(sys.argv) > 1 else "all")
