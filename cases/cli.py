"""The ``robustsets`` command line (top floor: it reaches every layer).

Commands
--------
``plot``      draw sets stored as JSON set files (1-D to 3-D, optionally projected)
``mrpi``      minimal robust positively invariant set of a problem file
``maxrpi``    maximal (robust) positively invariant set of a problem file
``mria``      minimal robust invariant attractor (MRIA, chapter 5) of a problem file
``roa``       region of attraction of the optimization-free controller (chapter 4)
``nstep``     N-step (robust) controllable set of a problem file (explicit or implicit)
``template``  fixed-complexity RPI polytope of a problem file (one LP, Trodden 2016)
``figures``   regenerate dissertation figures by number
``demo``      the fin-stabilizer design and closed loop, with its figures
``verify``    Monte-Carlo verification of the optimization-free controller of a problem file

Conventions (docs/cli.md)
-------------------------
A command is required.  Every problem is reported in one line on standard error,
``robustsets COMMAND: KIND: MESSAGE`` with KIND ``error`` or ``bad input`` (exit code 2:
bad usage, a malformed file — named with its field — or data the library refuses) and
``not converged`` or ``failed`` (exit code 1: the computation did not succeed).
``--debug`` shows tracebacks.  Output files are never overwritten without ``--force``,
and every command refuses in the same words.  Coordinates are named x1 ... xn, on the
axes and in ``--project``.  The computations live in :mod:`cases.runners`, the drawing
in ``cases._cli_draw``, the printed summaries in ``cases._cli_text`` and the argument
parser with its help texts in ``cases._cli_parser`` (:func:`build_parser`, re-exported
here); this module runs the commands and turns their errors into exit codes.
"""

from __future__ import annotations

import argparse
import json
import sys
import traceback
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any, TextIO

import robustsets
from cases._cli_draw import AnySet
from cases._cli_draw import axis_labels as _axis_labels
from cases._cli_draw import drawable as _drawable
from cases._cli_draw import has_display as _has_display
from cases._cli_draw import interactive_backend as _interactive_backend
from cases._cli_draw import keep_coordinates as _keep_coordinates
from cases._cli_draw import new_figure as _new_figure
from cases._cli_draw import plot_sets as _plot_sets
from cases._cli_draw import save_figure as _save_figure
from cases._cli_parser import _PROBLEM_HELP, build_parser
from cases._cli_text import fmt as _fmt
from cases._cli_text import jsonable as _jsonable
from cases._cli_text import margin as _margin
from cases._cli_text import print_diagnostics as _print_diagnostics
from cases._cli_text import set_summary as _set_summary
from cases._cli_text import verify_summary as _verify_summary
from robustsets import DEFAULT_TOLERANCE
from robustsets.errors import (
    FileFormatError,
    InvalidInputError,
    NotConvergedError,
    RobustSetsError,
)

__all__ = ["main", "build_parser", "UsageError", "EXIT_OK", "EXIT_FAILED", "EXIT_USAGE"]

EXIT_OK, EXIT_FAILED, EXIT_USAGE = 0, 1, 2


class UsageError(Exception):
    """Bad usage detected after parsing (existing output without --force, ...): exit 2."""


class ComputationFailed(Exception):
    """A computation failed in a way the library does not raise itself: exit 1."""


# ----------------------------------------------------------------------------- helpers

def _out(stream: TextIO | None = None) -> TextIO:
    return sys.stdout if stream is None else stream


def _check_writable(paths: Sequence[Path], force: bool) -> None:
    """Refuse (exit 2) to overwrite existing files unless ``force``."""
    if force:
        return
    existing = [str(p) for p in paths if p.exists()]
    if existing:
        names = ", ".join(existing[:3])
        if len(existing) > 3:
            names += f" and {len(existing) - 3} more"
        raise UsageError(f"{names} already exist{'s' if len(existing) == 1 else ''}; "
                         "pass --force to overwrite")


def _coords(dims: Sequence[int]) -> str:
    """The coordinate names of 0-based indices: [0, 2] -> 'x1, x3'."""
    return ", ".join(f"x{d + 1}" for d in dims)


def _projected(P: AnySet, dims: Sequence[int] | None, where: str) -> robustsets.Polytope:
    """The explicit polytope drawn for ``P`` on the coordinates ``dims`` (all when None):
    the coordinates are kept first, each set type its cheap way (a ProjectedPolytope stays
    implicit), and only the 1- to 3-D result is made explicit (``_cli_draw.drawable``)."""
    if dims is None:
        return _drawable(P)
    bad = [d for d in dims if d >= P.dim]
    if bad:
        raise UsageError(f"{where}: coordinate x{bad[0] + 1} does not exist in a set of "
                         f"dimension {P.dim} (its coordinates are x1 to x{P.dim})")
    return _drawable(_keep_coordinates(P, dims))


# ----------------------------------------------------------------------------- plot

def _cmd_plot(args: argparse.Namespace, stream: TextIO) -> int:
    from cases.problems import load_set_file

    sets: list[tuple[AnySet, str, dict]] = []
    style = dict(args.style or [])
    for name in args.files:
        path = Path(name)
        loaded = load_set_file(path)
        for j, P in enumerate(loaded):
            label = path.stem if len(loaded) == 1 else f"{path.stem}[{j}]"
            sets.append((P, label, style))
    dims = args.project
    dims0 = {P.dim for P, _, _ in sets}
    if len(dims0) > 1 and dims is None:
        listing = ", ".join(f"{lab} ({P.dim}-D)" for P, lab, _ in sets)
        raise UsageError(f"the sets have different dimensions: {listing}; use --project to "
                         "pick common coordinates")
    n = min(dims0)
    if dims is None and n > 3:
        raise UsageError(f"{args.files[0]}: the sets have dimension {n}; pass --project with at "
                         "most three coordinates, e.g. --project 1,2")
    shown = []
    for P, label, st in sets:
        if P.is_empty:
            stream.write(f"{label}: empty set, nothing to draw\n")
            continue
        shown.append((_projected(P, dims, label), label, st))
    if not shown:
        raise ComputationFailed("every set is empty; nothing to draw")
    ndim = len(dims) if dims is not None else n
    out = Path(args.out) if args.out else None
    show = out is None and _has_display() and _interactive_backend()
    if out is None and not show:
        out = Path("plot.png")
    if out is not None:
        _check_writable([out], args.force)
    if show:
        import matplotlib.pyplot as plt
        fig = plt.figure(figsize=(6.0, 5.0) if ndim > 1 else (6.0, 2.4))
        ax = fig.add_subplot(projection="3d") if ndim == 3 else fig.add_subplot()
    else:
        fig, ax = _new_figure(ndim)
    _plot_sets(ax, shown, ndim)
    _axis_labels(ax, dims if dims is not None else list(range(n)))
    if args.title:
        ax.set_title(args.title)
    if show:
        import matplotlib.pyplot as plt
        plt.show()
        return EXIT_OK
    assert out is not None
    out.parent.mkdir(parents=True, exist_ok=True)
    _save_figure(fig, out, args.dpi)
    stream.write(f"wrote {out}\n")
    return EXIT_OK


# ----------------------------------------------------------------------------- problems

def _output_paths(args: argparse.Namespace) -> tuple[Path, Path, Path]:
    """The set file, the PNG and the report: ``--out`` with .json, .png and _report.json
    added; default ``<PROBLEM stem>_set.json``, ``<PROBLEM stem>_set.png`` and
    ``<PROBLEM stem>_report.json`` in the working folder (a file holds one problem kind,
    so the command adds nothing to the name)."""
    if args.out:
        base = Path(args.out)
        if base.suffix.lower() in (".json", ".png"):
            base = base.with_suffix("")
        report = base.with_name(base.name + "_report.json")
    else:
        stem = Path(args.problem).stem
        base = Path(f"{stem}_set")
        report = Path(f"{stem}_report.json")
    return base.with_name(base.name + ".json"), base.with_name(base.name + ".png"), report


def _default_plot_dims(n: int, command: str, pb: Any) -> list[int]:
    if command == "mria":  # lifted space z = (x, w_prev): draw x
        n = pb.dims.get("n", n)
    return list(range(min(n, 3 if n == 3 else 2)))


def _cmd_problem(args: argparse.Namespace, stream: TextIO) -> int:
    from cases.problems import load_problem
    from cases.runners import run_problem

    command = args.command
    pb = load_problem(args.problem, expect=command)
    json_path, png_path, report_path = _output_paths(args)
    _check_writable([json_path, png_path, report_path], args.force)
    stream.write(f"{command}: {pb.title or Path(args.problem).name}\n")
    dims_text = ", ".join(f"{k} = {v}" for k, v in pb.dims.items())
    if dims_text:
        stream.write(f"  dimensions  {dims_text}\n")
    run = run_problem(pb, progress=args.progress)
    result = run.set
    if result.is_empty:
        reason = _EMPTY_REASON.get(command)
        raise ComputationFailed("the computed set is empty" + (f" ({reason})" if reason else ""))
    summary = _set_summary(result)
    info = {**run.diagnostics, **summary, "time [s]": run.seconds}
    _print_diagnostics(info, stream)
    json_path.parent.mkdir(parents=True, exist_ok=True)
    payload = result.to_dict()
    json_path.write_text(json.dumps(payload, indent=1) + "\n", encoding="utf-8")
    plot_dims = [k - 1 for k in pb.plot_dims] if pb.plot_dims is not None else \
        _default_plot_dims(result.dim, command, pb)
    drawn = bool(result.is_bounded)
    if drawn:
        note = _write_problem_png(png_path, result, run.context, plot_dims, command, pb)
    report = {"command": command, "problem file": str(args.problem), "title": pb.title,
              "dimensions": pb.dims, "options": pb.options, "diagnostics": run.diagnostics,
              "set": summary, "time [s]": run.seconds, "set file": str(json_path),
              "png": str(png_path) if drawn else None}
    report_path.parent.mkdir(parents=True, exist_ok=True)
    report_path.write_text(json.dumps(_jsonable(report), indent=1) + "\n", encoding="utf-8")
    stream.write(f"wrote {json_path}\n")
    if drawn:
        stream.write(f"wrote {png_path}{note}\n")
    else:
        stream.write(f"no picture: the set is unbounded ({png_path} not written)\n")
    stream.write(f"wrote {report_path}\n")
    return EXIT_OK


#: why each computing command can return the empty set
_EMPTY_REASON = {
    "mrpi": "the constraints admit no invariant set",
    "maxrpi": "the constraints admit no invariant set",
    "mria": "the constraints admit no invariant set",
    "roa": "the constraints admit no invariant set",
    "nstep": "no state in X can be steered into the target in N steps for every "
             "disturbance",
}


def _write_problem_png(png: Path, result: AnySet, context: list,
                       plot_dims: list[int], command: str, pb: Any) -> str:
    from cases.runners import TITLES

    bad = [d for d in plot_dims if d >= result.dim]
    if bad:
        raise FileFormatError(f"{pb.path.name}: field 'plot_dims': coordinate x{bad[0] + 1} "
                              f"does not exist in the {result.dim}-D result")
    fig, ax = _new_figure(len(plot_dims))
    layers = []
    for S, label, st in context:
        if S.dim == result.dim and S.is_bounded and not S.is_empty:
            layers.append((_projected(S, plot_dims, label), label,
                           {"color": "0.6", **st}))
    projected = list(plot_dims) != list(range(result.dim))
    label = TITLES[command] + (f", projected onto {_coords(plot_dims)}" if projected else "")
    layers.append((_projected(result, plot_dims, command), label,
                   {"color": "C0", "alpha": 0.6}))
    _plot_sets(ax, layers, len(plot_dims))
    _axis_labels(ax, plot_dims)
    ax.set_title(pb.title or TITLES[command], fontsize="medium")
    _save_figure(fig, png, 120)
    if projected:
        return f" (projection onto {_coords(plot_dims)})"
    return ""


# ----------------------------------------------------------------------------- figures/demo

def _cmd_figures(args: argparse.Namespace, stream: TextIO) -> int:
    from cases import figures

    if args.list:
        avail = figures.available()
        if not avail:
            stream.write("no figures are registered in this installation\n")
        for number, title in avail:
            stream.write(f"{number:>5}  {title}\n")
        return EXIT_OK
    if args.all and args.ids:
        raise UsageError("give figure numbers or --all, not both")
    if not args.all and not args.ids:
        raise UsageError("name the figures to generate (e.g. 4.6 5.2), or pass --all or --list")
    known = [k for k, _ in figures.available()]
    wanted = known if args.all else list(dict.fromkeys(args.ids))
    unknown = [k for k in wanted if k not in known]
    if unknown:
        raise UsageError(f"unknown figure number(s) {', '.join(unknown)}; available: "
                         f"{', '.join(known) or 'none'} (see robustsets figures --list)")
    if not wanted:
        raise ComputationFailed("no figures are registered in this installation")
    out = Path(args.out)
    _check_writable(_figure_files(out, wanted), args.force)
    for k in wanted:
        (res,) = figures.generate([k], out, quick=args.quick)
        head = ", ".join(f"{a} = {_fmt(b)}" for a, b in list(res.headline.items())[:4])
        stream.write(f"figure {res.number}: {res.title}\n  wrote {res.png} and {res.json.name}"
                     f"{'; ' + head if head else ''}\n")
    return EXIT_OK


def _figure_files(out: Path, numbers: Sequence[str]) -> list[Path]:
    """The PNG and JSON file of each figure number, as ``figures.generate`` names them."""
    files = []
    for k in numbers:
        stem = "fig_" + k.replace(".", "_")
        files += [out / f"{stem}.png", out / f"{stem}.json"]
    return files


def _cmd_demo(args: argparse.Namespace, stream: TextIO) -> int:
    from cases import demo

    out = Path(args.out)
    # checked here so that the refusal reads like every other command's
    _check_writable([out / "summary.json", *_figure_files(out, demo.DEMO_FIGURES)],
                    args.force)
    demo.run_demo(out, quick=args.quick, force=args.force, stream=stream)
    return EXIT_OK


def _cmd_verify(args: argparse.Namespace, stream: TextIO) -> int:
    from cases.problems import load_problem
    from controllers.verification import verify_problem

    pb = load_problem(args.problem, expect="verify")
    out = Path(args.out) if args.out else Path(f"{Path(args.problem).stem}_report.json")
    _check_writable([out], args.force)
    values, options = dict(pb.values), dict(pb.options)
    if args.trials is not None:
        if args.trials < 1:
            raise UsageError(f"--trials must be at least 1; got {args.trials}")
        values["trials"] = args.trials
    if args.dask is not None:
        options["backend"] = "dask"
        options["scheduler"] = None if args.dask == "local" else args.dask
    stream.write(f"verify: {pb.title or Path(args.problem).name}\n")
    rep = verify_problem(values, options, source=pb.path.name)
    _print_diagnostics(_verify_summary(rep, DEFAULT_TOLERANCE.feasibility), stream)
    out.parent.mkdir(parents=True, exist_ok=True)
    rep.save(out)
    stream.write(f"wrote {out}\n")
    if not rep.passed:
        raise ComputationFailed(
            f"{rep.violating_trials} of {rep.trials} trials violate the constraints (smallest "
            f"margin {_margin(rep.min_margin, DEFAULT_TOLERANCE.feasibility)}); "
            f"the failing disturbance sequences are in {out}")
    return EXIT_OK


_COMMANDS: dict[str, Callable[[argparse.Namespace, TextIO], int]] = {
    "plot": _cmd_plot, "figures": _cmd_figures, "demo": _cmd_demo, "verify": _cmd_verify,
    **{k: _cmd_problem for k in _PROBLEM_HELP},
}


def _one_line(exc: BaseException) -> str:
    lines = [ln for ln in str(exc).strip().splitlines() if ln.strip()]
    return lines[0] if lines else type(exc).__name__


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the console script; returns the exit code.

    Parameters
    ----------
    argv
        Arguments without the program name (default ``sys.argv[1:]``).

    Returns
    -------
    int
        0 success, 1 the computation failed, 2 bad usage or bad input.
    """
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:  # argparse: --help/--version (0) or a usage error (2)
        return int(exc.code or 0)
    debug = bool(getattr(args, "debug", False))
    prog = f"robustsets {args.command}"
    try:
        return _COMMANDS[args.command](args, sys.stdout)
    except KeyboardInterrupt:
        sys.stderr.write(f"{prog}: interrupted\n")
        return 130
    except Exception as exc:
        code, kind = _classify(exc)
        if debug:
            traceback.print_exc()
        sys.stderr.write(f"{prog}: {kind}: {_one_line(exc)}\n")
        if kind == "internal error" and not debug:
            sys.stderr.write(f"{prog}: run again with --debug for the traceback\n")
        return code


def _classify(exc: BaseException) -> tuple[int, str]:
    if isinstance(exc, (UsageError, FileFormatError)):
        return EXIT_USAGE, "error"
    if isinstance(exc, InvalidInputError):  # includes DimensionMismatchError
        return EXIT_USAGE, "bad input"
    if isinstance(exc, NotConvergedError):
        return EXIT_FAILED, "not converged"
    if isinstance(exc, (RobustSetsError, ComputationFailed)):
        return EXIT_FAILED, "failed"
    return EXIT_FAILED, "internal error"


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
