"""Cold compile of everything a pendulum MPC needs (issue 18: <= 20 s on 2 cores).

Each row runs a fresh interpreter with *empty* ``NUMBA_CACHE_DIR`` and
``ROBUSTSETS_CACHE_DIR`` (temporary directories, removed afterwards) that builds the
pendulum problem of the bench (cases.inverted_pendulum.benchmark_ocp, N = 20), prepares
it, and runs one InPA-SQP solve with three MPC steps and one ActiveSetSQP solve; the row's
time is the wall time of that interpreter, the note gives its CPU seconds (with the
warm-up's child, which it waits for; and split into the child's and the measured
process's), the load average when it started, and which kernels were compiled where; a
``warm_up`` row is ok when the solves after the warm-up compiled no engine kernel.

* ``warm_up``: :class:`controllers.nmpc.compiled.warmup.EngineWarmUp` started before
  the problem is built -- a child process compiles rows of the engine kernels' signature
  table (heaviest first) while the caller traces the model, builds its kernels and then
  takes the rows left (two cores);
* ``one process`` (full run only): the model kernels built first, then the engine
  kernels at the first solve, one after the other (what happens without the warm-up).
"""

from __future__ import annotations

import json
import os
import resource
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
TARGET_S = 20.0


def pendulum_mpc(ocp: Any) -> None:
    """The measured solves: one InPA-SQP solve and three MPC steps, one ActiveSetSQP solve."""
    import numpy as np

    from controllers.nmpc import ActiveSetSQP, InPASQP

    x0 = np.array([np.pi - 0.5, 0.0, 0.3, 0.0])
    solver = InPASQP(ocp, raise_on_failure=False)
    res = solver.solve(x0)
    for _ in range(3):
        res = solver.step(res.x[1] + 0.01)
    ActiveSetSQP(ocp, raise_on_failure=False).solve(x0)


def _cold_child(mode: str) -> None:  # pragma: no cover - runs in the measured interpreter
    """The measured program (``mode``: "warm_up" or "one process"); prints one JSON line."""
    t0 = time.perf_counter()
    from cases.inverted_pendulum import benchmark_ocp
    from controllers.nmpc.compiled import warmup

    job = warmup.EngineWarmUp.start() if mode == "warm_up" else None
    t_start, cpu_start = time.perf_counter() - t0, time.process_time()
    ocp = benchmark_ocp(20)  # tracing and code generation: beside the child's compile
    t_problem = time.perf_counter() - t0
    report = None
    if job is not None:
        report = job.finish(ocp)
    else:
        ocp.model.kernels.build()
    t_prepared = time.perf_counter() - t0
    cpu_prepared = time.process_time()
    before = {n for n, d in warmup._dispatchers() if sum(d.stats.cache_misses.values())}
    pendulum_mpc(ocp)
    here = [n for n, d in warmup._dispatchers() if sum(d.stats.cache_misses.values())]
    out: dict[str, Any] = {"start_s": t_start, "cpu_start_s": cpu_start,
                           "problem_s": t_problem,
                           "prepared_s": t_prepared, "total_s": time.perf_counter() - t0,
                           "cpu_prepared_s": cpu_prepared, "cpu_here_s": time.process_time(),
                           "compiled_here": here,
                           "compiled_in_solves": sorted(set(here) - before)}
    if report is not None:
        out.update(engine=report.engine, child_s=report.engine_seconds,
                   caller_share=list(report.here), table_errors=list(report.table_errors),
                   child_import_s=report.engine_import_seconds,
                   child_problem_s=report.engine_problem_seconds,
                   child_cpu_s=report.engine_cpu_seconds, child_compiled=list(report.compiled),
                   model_s=list(report.model_seconds))
    print("RS_COLD " + json.dumps(out))


def cold_run(mode: str) -> dict[str, Any]:
    """Run :func:`_cold_child` in a fresh interpreter with empty caches; its wall and CPU
    seconds (children included) and its JSON line."""
    caches = [tempfile.mkdtemp(prefix="rs-cold-") for _ in range(2)]
    env = {**os.environ, "NUMBA_CACHE_DIR": caches[0], "ROBUSTSETS_CACHE_DIR": caches[1],
           "PYTHONPATH": os.pathsep.join([str(ROOT), *filter(None, [os.environ.get(
               "PYTHONPATH")])])}
    env.pop("ROBUSTSETS_JIT", None)
    load = os.getloadavg()[0]
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    try:
        proc = subprocess.run(
            [sys.executable, "-c",
             f"from bench.nmpc_compile_bench import _cold_child; _cold_child({mode!r})"],
            capture_output=True, text=True, env=env, cwd=ROOT, timeout=900)
    finally:
        wall = time.perf_counter() - t0
        for c in caches:
            shutil.rmtree(c, ignore_errors=True)
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    line = next((ln for ln in proc.stdout.splitlines() if ln.startswith("RS_COLD ")), None)
    got = json.loads(line[len("RS_COLD "):]) if line else {
        "error": f"exit code {proc.returncode}: {proc.stderr.strip()[-300:]}"}
    return {"wall_s": wall, "cpu_s": cpu, "load": load, **got}


def critical_cpu(r: dict[str, Any]) -> float:
    """The longer of the two processes' paths in CPU seconds: the measured process's whole
    CPU time, or its CPU time until the child started plus the child's plus its own after
    the warm-up (the solves).  On two free cores this is the wall time; on a shared
    machine the wall time also holds the waits for a core.

    Parameters
    ----------
    r
        A :func:`cold_run` result of the ``warm_up`` mode.

    Returns
    -------
    float
        Seconds.
    """
    after = r["cpu_here_s"] - r["cpu_prepared_s"]
    return max(r["cpu_here_s"], r["cpu_start_s"] + r.get("child_cpu_s", 0.0) + after)


def _row(mode: str, r: dict[str, Any]) -> dict[str, Any]:
    case = "cold compile, pendulum MPC N=20 (empty caches)"
    lib = f"robustsets ({mode})"
    if "error" in r:
        return {"case": case, "library": lib, "median_s": None, "p95_s": None, "ok": False,
                "note": f"the measured interpreter failed: {r['error']}"}
    note = (f"wall {r['wall_s']:.1f} s, CPU {r['cpu_s']:.1f} s (children included), load "
            f"average {r['load']:.2f} at the start, {os.cpu_count()} cores; ")
    if mode == "warm_up" and "cpu_here_s" in r:
        note += (f"critical path {critical_cpu(r):.1f} CPU s (the wall time on two free "
                 "cores); ")
    if mode == "warm_up":
        note += (f"engine kernels in a child process: {r.get('child_s', 0):.1f} s wall "
                 f"({r.get('child_import_s', 0):.1f} s imports), "
                 f"{r.get('child_cpu_s', 0):.1f} s CPU, {len(r.get('child_compiled', []))} "
                 f"kernels ({', '.join(r.get('child_compiled', []))}); measured process "
                 f"{r.get('cpu_here_s', 0):.1f} s CPU: model kernels "
                 f"{sum(r.get('model_s', [0])):.1f} s (after tracing, done at "
                 f"{r.get('problem_s', 0):.1f} s), its share of the engine table "
                 f"({', '.join(r.get('caller_share', []))}); ")
    here = r.get("compiled_here", [])
    late = r.get("compiled_in_solves", here)
    # with the warm-up the solves after it compile nothing
    ok = mode != "warm_up" or (not late and not r.get("table_errors"))
    note += (f"engine kernels compiled in the measured process: {len(here)}"
             + (f", {len(late)} of them in the solves ({', '.join(late)})" if late else "")
             + f"; target <= {TARGET_S:g} s wall on 2 cores")
    return {"case": case, "library": lib, "median_s": r["wall_s"], "p95_s": r["wall_s"],
            "ok": ok, "note": note + ("" if ok else "; the solves compiled kernels"),
            "cpu_s": r["cpu_s"], "load": r["load"]}


def run(quick: bool = False) -> list[dict[str, Any]]:
    """Rows of the cold compile (see the module docstring).

    Parameters
    ----------
    quick
        Only the ``warm_up`` row (about 20-30 s on a quiet 2-core machine).

    Returns
    -------
    list of dict
        One row per mode, with ``cpu_s`` and ``load`` besides the runner's keys.
    """
    modes = ("warm_up",) if quick else ("warm_up", "one process")
    return [_row(m, cold_run(m)) for m in modes]


if __name__ == "__main__":
    for row in run(quick="--quick" in sys.argv):
        print(row["library"], "|", row["note"])
