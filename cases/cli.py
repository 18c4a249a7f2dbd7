"""The ``robustsets`` command line (top floor: it reaches every layer).

Exit codes: 0 success, 1 the computation failed (not converged, infeasible, ...),
2 bad usage or bad input.  ``--debug`` shows tracebacks.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence

import robustsets

__all__ = ["main", "build_parser"]


def build_parser() -> argparse.ArgumentParser:
    """The argument parser with every sub-command."""
    parser = argparse.ArgumentParser(
        prog="robustsets",
        description="Polytopic set computation and robust constrained control "
                    "(Ghaemi 2010, reproduced).",
        epilog="Example: robustsets demo --out ./robustsets-demo",
    )
    parser.add_argument("--version", action="version",
                        version=f"robustsets {robustsets.__version__}")
    parser.add_argument("--debug", action="store_true", help="show tracebacks on errors")
    parser.add_subparsers(dest="command", metavar="COMMAND")
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the console script; returns the exit code."""
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.command is None:
        parser.print_help()
        return 0
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
