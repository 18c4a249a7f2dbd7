"""Shared test configuration: the Hypothesis profiles.

The README's test command (and so CI on a clean clone) runs the deterministic ``ci``
profile: every property test draws the same examples on every run, so a run that was
green stays green and a failure is reproducible.  ``HYPOTHESIS_PROFILE=explore`` draws
fresh random examples (use it to hunt for new counterexamples; a failure it finds
belongs in the tests as an ``@example``).
"""

from __future__ import annotations

import os

from hypothesis import settings

settings.register_profile("ci", derandomize=True)
settings.register_profile("explore", derandomize=False)
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "ci"))
