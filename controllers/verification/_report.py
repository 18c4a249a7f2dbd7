"""The report of a verification run and its failing trials, and their JSON file.

:class:`VerificationReport` (the per-trial margins, violating steps and steps to the
target of a :func:`~controllers.verification.verify` run, the failing trials and the
summary numbers derived from them), :class:`Failure` (one failing trial: its initial
state and disturbance sequence, which :func:`~controllers.verification.replay` runs
again), and the file format (:meth:`VerificationReport.save`, :func:`load_report`).

Separate from :mod:`controllers.verification.core`, which runs the closed loops and
fills these records (and re-exports the public names of this module): the report is
plain data and its file, with no simulation in it.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from robustsets.errors import FileFormatError

__all__ = ["VerificationReport", "Failure", "load_report", "REPORT_FORMAT"]

REPORT_FORMAT = "robustsets.verification-report"


@dataclass
class Failure:
    """One failing trial, with everything needed to replay it.

    Attributes
    ----------
    trial : global trial index (0 .. trials−1)
    batch, index : its batch and position in the batch
    step : first step k at which (u(k), x(k)) left Ω
    margin : the trial's worst margin (negative)
    x0 : (n,) initial state
    w : (steps, p) disturbance sequence
    """

    trial: int
    batch: int
    index: int
    step: int
    margin: float
    x0: np.ndarray
    w: np.ndarray

    def to_dict(self) -> dict[str, Any]:
        """The failure as a JSON-ready dictionary (arrays as nested lists).

        Returns
        -------
        dict
            The fields of the failure, read back by :meth:`from_dict`.
        """
        return {"trial": self.trial, "batch": self.batch, "index": self.index,
                "step": self.step, "margin": self.margin, "x0": self.x0.tolist(),
                "w": self.w.tolist()}

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> Failure:
        """The failure written by :meth:`to_dict`.

        Parameters
        ----------
        d : dict
            A dictionary with the fields of :class:`Failure`.

        Returns
        -------
        Failure
            The failure, with ``x0`` and ``w`` as float arrays.
        """
        return cls(int(d["trial"]), int(d["batch"]), int(d["index"]), int(d["step"]),
                   float(d["margin"]), np.asarray(d["x0"], float), np.asarray(d["w"], float))


@dataclass
class VerificationReport:
    """Outcome of :func:`verify`.

    Attributes
    ----------
    trials, steps, seed, batch_size, backend : the run's parameters
    margins : (trials,) worst constraint margin of each trial (unit rows of Ω)
    violating_steps : (trials,) number of steps at which the trial violated Ω
    reach_step : (trials,) first step with x(k) in the target set, −1 if never (or no
        target)
    failures : up to ``max_failures`` failing trials with their disturbance sequences
    seconds : wall time of the simulation (without the design)
    has_target : whether a target set was checked
    """

    trials: int
    steps: int
    seed: int
    batch_size: int
    backend: str
    margins: np.ndarray
    violating_steps: np.ndarray
    reach_step: np.ndarray
    failures: list[Failure] = field(default_factory=list)
    seconds: float = 0.0
    has_target: bool = False

    @property
    def violations(self) -> int:
        """Number of (trial, step) pairs with a constraint violation."""
        return int(self.violating_steps.sum())

    @property
    def violating_trials(self) -> int:
        """Number of trials with at least one constraint violation."""
        return int(np.count_nonzero(self.violating_steps))

    @property
    def passed(self) -> bool:
        """True when no trial violated a constraint."""
        return self.violations == 0

    @property
    def status(self) -> str:
        """``"satisfied"`` when no constraint was violated, else ``"violated"``."""
        return "satisfied" if self.passed else "violated"

    @property
    def min_margin(self) -> float:
        """Smallest constraint margin over all trials and steps (negative = violated)."""
        return float(np.min(self.margins)) if self.margins.size else float("inf")

    @property
    def worst_trial(self) -> int:
        """Index of the trial with the smallest margin (-1 when there is no trial)."""
        return int(np.argmin(self.margins)) if self.margins.size else -1

    @property
    def reached_fraction(self) -> float:
        """Fraction of trials that entered the target set (NaN without a target)."""
        return float(np.mean(self.reach_step >= 0)) if self.has_target else float("nan")

    @property
    def max_time_to_target(self) -> int | None:
        """Largest first step in the target over the trials that reached it (None: none did)."""
        r = self.reach_step[self.reach_step >= 0]
        return int(r.max()) if r.size else None

    @property
    def median_time_to_target(self) -> float | None:
        """Median first step in the target over the trials that reached it (None: none did)."""
        r = self.reach_step[self.reach_step >= 0]
        return float(np.median(r)) if r.size else None

    @property
    def trials_per_second(self) -> float:
        """Simulated trials per second of wall time (inf when no time was measured)."""
        return self.trials / self.seconds if self.seconds > 0 else float("inf")

    def summary(self) -> dict[str, Any]:
        """The headline numbers as a JSON-ready dictionary.

        Returns
        -------
        dict
            The run's parameters, pass/fail, violating trials and steps, the worst
            margin and trial, wall time and throughput, and (with a target) the
            time-to-target statistics.
        """
        out: dict[str, Any] = {
            "trials": self.trials, "steps": self.steps, "seed": self.seed,
            "batch_size": self.batch_size, "backend": self.backend,
            "status": self.status, "passed": self.passed,
            "violating trials": self.violating_trials, "violations": self.violations,
            "min margin": self.min_margin, "worst trial": self.worst_trial,
            "seconds": self.seconds, "trials/s": self.trials_per_second,
        }
        if self.has_target:
            out["reached target"] = self.reached_fraction
            out["max time to target [steps]"] = self.max_time_to_target
            out["median time to target [steps]"] = self.median_time_to_target
        out["saved failures"] = len(self.failures)
        return out

    def to_dict(self) -> dict[str, Any]:
        """The whole report as a JSON-ready dictionary (the format of :meth:`save`).

        Returns
        -------
        dict
            Format tag and version, :meth:`summary`, the per-trial arrays and the saved
            failures.
        """
        return {"format": REPORT_FORMAT, "version": 1, "summary": self.summary(),
                "trials": self.trials, "steps": self.steps, "seed": self.seed,
                "batch_size": self.batch_size, "backend": self.backend,
                "seconds": self.seconds, "has_target": self.has_target,
                "margins": self.margins.tolist(),
                "violating_steps": self.violating_steps.tolist(),
                "reach_step": self.reach_step.tolist(),
                "failures": [f.to_dict() for f in self.failures]}

    def save(self, path: str | Path) -> Path:
        """Write the report (with the failing disturbance sequences) as JSON.

        Parameters
        ----------
        path : str or pathlib.Path
            The file to write (overwritten).

        Returns
        -------
        pathlib.Path
            The path written.
        """
        p = Path(path)
        p.write_text(json.dumps(self.to_dict(), indent=1) + "\n", encoding="utf-8")
        return p


def load_report(path: str | Path) -> VerificationReport:
    """Read a report written by :meth:`VerificationReport.save`.

    Parameters
    ----------
    path : str or pathlib.Path
        The JSON file.

    Returns
    -------
    VerificationReport
        The report, with its failures.

    Raises
    ------
    FileFormatError
        When the file is missing, is not JSON, is not a verification report, or a field
        is missing or malformed (the message names the field).
    """
    p = Path(path)
    try:
        d = json.loads(p.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise FileFormatError(f"{p}: no such file") from None
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise FileFormatError(f"{p}: not a verification report ({exc})") from None
    if not isinstance(d, dict) or d.get("format") != REPORT_FORMAT:
        raise FileFormatError(f"{p}: field 'format': expected {REPORT_FORMAT!r}")
    try:
        return VerificationReport(
            int(d["trials"]), int(d["steps"]), int(d["seed"]), int(d["batch_size"]),
            str(d["backend"]), np.asarray(d["margins"], float),
            np.asarray(d["violating_steps"], int), np.asarray(d["reach_step"], int),
            [Failure.from_dict(f) for f in d["failures"]], float(d["seconds"]),
            bool(d["has_target"]))
    except (KeyError, TypeError, ValueError) as exc:
        raise FileFormatError(f"{p}: field {exc.args[0]!r}: missing or malformed") from None
