"""The grammar of the ``robustsets`` command line: its argument parser and help texts.

:func:`build_parser` (every sub-command with its arguments, descriptions, examples and
exit codes), the help texts of the problem commands (``_SHORT_HELP``,
``_PROBLEM_HELP``, whose keys are the problem commands), the help formatter and the
argument types of ``--project`` and ``--style``.

Separate from :mod:`cases.cli`, which runs the commands, reports errors and re-exports
:func:`build_parser` (the docs build prints every command's ``--help`` from it): this
module says what a command line may contain, not what a command does.
"""

from __future__ import annotations

import argparse
import json
from typing import Any

import robustsets

__all__ = ["build_parser"]


def _parse_dims(text: str) -> list[int]:
    """``--project 1,3`` -> the 0-based indices [0, 2] of the coordinates x1, x3."""
    try:
        numbers = [int(t) for t in text.replace(" ", "").split(",") if t != ""]
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"expected comma-separated coordinate numbers such as 1,2; got {text!r}") from None
    if not 1 <= len(numbers) <= 3:
        raise argparse.ArgumentTypeError(f"give 1 to 3 coordinates; got {len(numbers)}")
    if len(set(numbers)) != len(numbers) or min(numbers) < 1:
        raise argparse.ArgumentTypeError(
            f"coordinates must be distinct and >= 1 (x1 is 1); got {text!r}")
    return [k - 1 for k in numbers]


def _parse_style(text: str) -> tuple[str, Any]:
    if "=" not in text:
        raise argparse.ArgumentTypeError(f"expected KEY=VALUE (e.g. alpha=0.3); got {text!r}")
    key, value = text.split("=", 1)
    key = key.strip()
    if not key.isidentifier():
        raise argparse.ArgumentTypeError(f"style key {key!r} is not a valid name")
    try:
        parsed: Any = json.loads(value)
    except json.JSONDecodeError:
        parsed = value
    return key, parsed


_SHORT_HELP = {
    "mrpi": "minimal robust positively invariant set (outer approximation)",
    "maxrpi": "maximal (robust) positively invariant set",
    "mria": "minimal robust invariant attractor, MRIA (chapter 5)",
    "roa": "region of attraction of the optimization-free controller (chapter 4)",
    "nstep": "N-step (robust) controllable set (explicit or implicit)",
    "template": "fixed-complexity RPI polytope by one LP (Trodden 2016)",
}

_PROBLEM_HELP = {
    "mrpi": ("outer epsilon-approximation of the minimal robust positively invariant set "
             "F of x+ = A x + w (Rakovic et al. 2005)", "docs/examples/mrpi.json"),
    "maxrpi": ("maximal (robust) positively invariant subset O of X for x+ = (A + B K) x (+ w)",
               "docs/examples/maxrpi.json"),
    "mria": ("approximation of the minimal robust invariant attractor (MRIA) of chapter 5 "
             "(rate-bounded disturbances, lifted space (x, w_prev))",
             "docs/examples/mria.json"),
    "roa": ("region of attraction of the optimization-free robust controller (chapter 4, "
            "Thm 4.2.2)", "docs/examples/roa.json"),
    "nstep": ("N-step (robust) controllable set K_N of x+ = A x + B u (+ w) into a target "
              "set; with the options method = \"lifted\" and representation = \"implicit\" "
              "it is kept as a projection (a ProjectedPolytope set file) and no projection "
              "is formed", "docs/examples/nstep.json"),
    "template": ("robust positively invariant polytope {x : T x <= c} of fixed complexity "
                 "for x+ = A x + w, by one linear program on the template directions T "
                 "(Trodden 2016)", "docs/examples/template.json"),
}


class _Formatter(argparse.RawDescriptionHelpFormatter):
    """Wraps the description to the terminal, keeps the epilog's examples as written."""

    def _fill_text(self, text: str, width: int, indent: str) -> str:
        if text.startswith(("example", "exit codes")):
            return super()._fill_text(text, width, indent)
        import textwrap
        return textwrap.fill(" ".join(text.split()), width, initial_indent=indent,
                             subsequent_indent=indent)


def build_parser() -> argparse.ArgumentParser:
    """The argument parser with every sub-command.

    Returns
    -------
    argparse.ArgumentParser
        ``robustsets`` with the commands plot, mrpi, maxrpi, mria, roa, nstep, template,
        figures, demo and verify (a command is required).
    """
    common = argparse.ArgumentParser(add_help=False)
    common.add_argument("--debug", action="store_true", default=argparse.SUPPRESS,
                        help="show the traceback of an error")

    parser = argparse.ArgumentParser(
        prog="robustsets",
        formatter_class=_Formatter,
        description="Polytopic set computation and robust constrained control "
                    "(Ghaemi 2010, reproduced).",
        epilog="examples:\n"
               "  robustsets demo --out ./robustsets-demo\n"
               "  robustsets mrpi docs/examples/mrpi.json --progress\n"
               "  robustsets nstep docs/examples/nstep.json --out K\n"
               "  robustsets template docs/examples/template.json\n"
               "  robustsets plot mrpi_set.json --out F.png\n"
               "  robustsets plot K.json --project 1,4 --out K_x1_x4.png\n"
               "  robustsets figures --list\n\n"
               "exit codes: 0 success, 1 computation failed (not converged, infeasible), "
               "2 bad usage or input",
    )
    parser.add_argument("--version", action="version",
                        version=f"robustsets {robustsets.__version__}")
    parser.add_argument("--debug", action="store_true", help="show the traceback of an error")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)

    p = sub.add_parser(
        "plot", parents=[common], formatter_class=_Formatter,
        help="draw sets stored in JSON set files",
        description="Draw one or more sets stored as JSON set files (Polytope, Zonotope "
                    "or ProjectedPolytope, as written by the other commands and by "
                    "robustsets.save), 1-D to 3-D, optionally projected onto some "
                    "coordinates (a ProjectedPolytope keeps them without forming its "
                    "projection; only the drawn 2-D or 3-D shadow is made explicit).  "
                    "Without --out, a window opens when a display exists; otherwise "
                    "plot.png is written.",
        epilog="examples:\n"
               "  robustsets plot O.json F.json --out sets.png\n"
               "  robustsets plot lifted.json --project 1,2 --style alpha=0.3 "
               "--style edgecolor=k\n")
    p.add_argument("files", nargs="+", metavar="FILE", help="set file(s) (JSON)")
    p.add_argument("--project", type=_parse_dims, metavar="DIMS",
                   help="coordinates to draw, by number and comma-separated: 1,2 draws x1 "
                        "and x2 (at most three)")
    p.add_argument("--out", metavar="PNG", help="write the picture to this file")
    p.add_argument("--style", type=_parse_style, action="append", metavar="KEY=VALUE",
                   help="matplotlib style for every set (repeatable; VALUE is JSON or text), "
                        "e.g. alpha=0.3, color=red, linewidth=2")
    p.add_argument("--title", help="title of the plot")
    p.add_argument("--dpi", type=int, default=130, help="resolution of the PNG (default 130)")
    p.add_argument("--force", action="store_true", help="overwrite an existing PNG")

    for name, (text, example) in _PROBLEM_HELP.items():
        q = sub.add_parser(
            name, parents=[common], formatter_class=_Formatter, help=_SHORT_HELP[name],
            description=f"Compute the {text} for the problem file PROBLEM, print the "
                        "diagnostics, and write the set as JSON (a set file for "
                        "'robustsets plot' and robustsets.load), a PNG and a JSON report "
                        "of the diagnostics.  The problem-file schema is documented in "
                        "docs/problem_files.md.",
            epilog=f"example:\n  robustsets {name} {example} --out result/{name}\n"
                   f"  (writes result/{name}.json, result/{name}.png and "
                   f"result/{name}_report.json)\n\n"
                   "exit codes: 0 success, 1 computation failed, 2 bad usage or input")
        q.add_argument("problem", metavar="PROBLEM", help="problem file (JSON)")
        q.add_argument("--out", metavar="PATH",
                       help="output path without suffix (default: ./<PROBLEM stem>_set); "
                            ".json, .png and _report.json are added (default report: "
                            "./<PROBLEM stem>_report.json)")
        q.add_argument("--progress", action="store_true", help="show a progress bar on stderr")
        q.add_argument("--force", action="store_true", help="overwrite existing outputs")

    f = sub.add_parser(
        "figures", parents=[common], formatter_class=_Formatter,
        help="regenerate dissertation figures by number",
        description="Regenerate figures of the dissertation by number; each is written as "
                    "fig_<number>.png beside fig_<number>.json (the numbers it plots).",
        epilog="examples:\n  robustsets figures --list\n"
               "  robustsets figures 4.6 5.2 --out figs\n"
               "  robustsets figures --all --quick --out figs\n")
    f.add_argument("ids", nargs="*", metavar="ID", help="figure numbers, e.g. 4.6 5.2")
    f.add_argument("--all", action="store_true", help="every registered figure")
    f.add_argument("--list", action="store_true", help="list the registered figures and exit")
    f.add_argument("--out", default="robustsets-figures", metavar="DIR",
                   help="output folder (default ./robustsets-figures)")
    f.add_argument("--quick", action="store_true",
                   help="coarser, faster computations (same figures)")
    f.add_argument("--force", action="store_true", help="overwrite existing figure files")

    d = sub.add_parser(
        "demo", parents=[common], formatter_class=_Formatter,
        help="fin-stabilizer design and closed loop, with figures",
        description="Run the ship fin-stabilizer case of chapters 4 and 5: design the "
                    "optimization-free robust controller, simulate the closed loop, print a "
                    "short summary and write its figures.",
        epilog="example:\n  robustsets demo --out ./robustsets-demo --quick\n")
    d.add_argument("--out", default="robustsets-demo", metavar="DIR",
                   help="output folder (default ./robustsets-demo)")
    d.add_argument("--quick", action="store_true", help="coarser, faster computations")
    d.add_argument("--force", action="store_true", help="overwrite existing outputs")

    v = sub.add_parser(
        "verify", parents=[common], formatter_class=_Formatter,
        help="Monte-Carlo verification of the chapter-4 controller",
        description="Design the optimization-free robust controller of the problem file "
                    "PROBLEM ('problem': 'verify'), run its closed loop for many sampled "
                    "disturbance sequences (vectorised batches, or a Dask cluster), print "
                    "violations, worst margin and time to the terminal set, and write the "
                    "report (with the failing disturbance sequences for replay) as JSON.",
        epilog="example:\n  robustsets verify fin_verify.json --out report.json --dask\n\n"
               "exit codes: 0 no violation, 1 violations found (or the computation "
               "failed), 2 bad usage or input")
    v.add_argument("problem", metavar="PROBLEM", help="problem file (JSON)")
    v.add_argument("--out", metavar="JSON",
                   help="report file (default: ./<PROBLEM stem>_report.json)")
    v.add_argument("--trials", type=int, help="override the file's number of trials")
    v.add_argument("--dask", metavar="ADDRESS", nargs="?", const="local",
                   help="run on dask.distributed: a scheduler address, or a local cluster")
    v.add_argument("--force", action="store_true", help="overwrite an existing report")
    return parser
