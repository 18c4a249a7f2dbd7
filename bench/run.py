"""Benchmark runner: ``python -m bench [--quick] [--only NAME ...]``.

Collects every module ``bench/<area>_bench.py``; each exposes
``run(quick: bool = False) -> list[dict]`` returning rows with the keys
``case``, ``library``, ``median_s``, ``p95_s``, ``ok`` and ``note`` (more keys are kept
in the JSON).  Rows of one case are compared in the same run: the table gives each
library's time and its ratio to robustsets.  Results go to ``bench/results/results.md``
and ``bench/results/results.json`` together with the machine's description.
"""

from __future__ import annotations

import argparse
import importlib
import json
import os
import platform
import sys
import time
import traceback
from pathlib import Path

HERE = Path(__file__).resolve().parent
RESULTS = HERE / "results"


def discover() -> list[str]:
    """Names of the benchmark modules (``<area>_bench``), sorted."""
    return sorted(p.stem for p in HERE.glob("*_bench.py"))


def _fmt(t: float | None) -> str:
    if t is None:
        return "—"
    if t < 1e-3:
        return f"{t * 1e6:.1f} µs"
    if t < 1.0:
        return f"{t * 1e3:.2f} ms"
    return f"{t:.2f} s"


def _table(rows: list[dict]) -> str:
    lines = ["| module | case | library | median | p95 | × robustsets | ok | note |",
             "|---|---|---|---|---|---|---|---|"]
    ref: dict[tuple[str, str], float] = {}
    for r in rows:
        lib = str(r.get("library", ""))
        if lib.startswith("robustsets") and r.get("median_s"):
            ref.setdefault((r["module"], r["case"]), float(r["median_s"]))
    for r in rows:
        base = ref.get((r["module"], r["case"]))
        med = r.get("median_s")
        ratio = f"{med / base:.1f}" if (base and med) else "—"
        note = str(r.get("note", "")).replace("|", "/").replace("\n", " ")
        lines.append(f"| {r['module']} | {r['case']} | {r.get('library', '')} | "
                     f"{_fmt(med)} | {_fmt(r.get('p95_s'))} | {ratio} | "
                     f"{'yes' if r.get('ok') else 'no'} | {note} |")
    return "\n".join(lines)


def _child(name: str, quick: bool, memory_gb: float, conn) -> None:  # pragma: no cover
    try:
        import resource
        cap = int(memory_gb * 2**30)
        resource.setrlimit(resource.RLIMIT_AS, (cap, cap))
    except (ImportError, ValueError, OSError):
        pass
    try:
        mod = importlib.import_module(f"bench.{name}")
        conn.send(mod.run(quick=quick))
    except BaseException as exc:  # a broken module is reported, the rest still runs
        traceback.print_exc(file=sys.stderr)
        conn.send([{"case": "(module failed)", "library": "-", "median_s": None,
                    "p95_s": None, "ok": False, "note": f"{type(exc).__name__}: {exc}"}])


def _run_isolated(name: str, quick: bool, memory_gb: float, timeout: float) -> list[dict]:
    """Run one benchmark module in a child process under a memory cap and a time limit."""
    import multiprocessing as mp
    ctx = mp.get_context("fork")
    parent, child = ctx.Pipe(duplex=False)
    proc = ctx.Process(target=_child, args=(name, quick, memory_gb, child))
    proc.start()
    child.close()
    rows: list[dict] | None = None
    if parent.poll(timeout):
        try:
            rows = parent.recv()
        except EOFError:
            rows = None
    proc.join(5)
    if proc.is_alive():
        proc.kill()
    if rows is None:
        why = "timed out" if proc.exitcode is None else f"died (exit code {proc.exitcode})"
        rows = [{"case": "(module failed)", "library": "-", "median_s": None, "p95_s": None,
                 "ok": False, "note": f"module {why}; see stderr"}]
    return rows


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m bench", description=__doc__.split("\n")[0])
    parser.add_argument("--quick", action="store_true", help="smaller sizes, fewer repeats")
    parser.add_argument("--only", nargs="*", default=None, help="module names to run")
    parser.add_argument("--memory-gb", type=float, default=8.0,
                        help="address-space cap per module (a peer that exhausts memory, "
                             "e.g. tulip's Fourier-Motzkin in 6-D, fails alone)")
    parser.add_argument("--timeout", type=float, default=1800.0, help="seconds per module")
    args = parser.parse_args(argv)
    sys.path.insert(0, str(HERE.parent))
    names = discover() if not args.only else [n if n.endswith("_bench") else f"{n}_bench"
                                              for n in args.only]
    rows: list[dict] = []
    for name in names:
        t0 = time.perf_counter()
        got = _run_isolated(name, args.quick, args.memory_gb, args.timeout)
        for r in got:
            r["module"] = name.removesuffix("_bench")
        rows.extend(got)
        print(f"{name}: {len(got)} rows in {time.perf_counter() - t0:.1f} s", file=sys.stderr)
    RESULTS.mkdir(exist_ok=True)
    machine = {"python": platform.python_version(), "machine": platform.machine(),
               "cpus": os.cpu_count(), "platform": platform.platform(),
               "date": time.strftime("%Y-%m-%d %H:%M:%S")}
    (RESULTS / "results.json").write_text(json.dumps({"machine": machine, "rows": rows},
                                                     indent=1, default=str))
    md = (f"# Benchmark results\n\nMachine: {machine['platform']}, {machine['cpus']} cores, "
          f"Python {machine['python']}, {machine['date']}.\n\n{_table(rows)}\n")
    (RESULTS / "results.md").write_text(md)
    print(md)
    return 0


if __name__ == "__main__":
    sys.exit(main())
