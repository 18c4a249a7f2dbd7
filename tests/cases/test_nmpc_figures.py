"""The figure generators of the chapter-3 cases (DC/DC converter, model ship) run.

Each writes its PNG and JSON (quick mode) with the headline and data the figure
scripts promise; the generators live in ``cases/_dcdc_figures.py`` and
``cases/_ship_figures.py`` and are registered by importing the case modules.
"""

from __future__ import annotations

import json

import pytest

from cases.figures import generate


@pytest.mark.parametrize("number", ["3.3", "3.5", "3.9", "3.16"])
def test_chapter3_figure_writes_png_and_json(number, tmp_path):
    (out,) = generate([number], tmp_path, quick=True)
    assert out.png.exists() and out.png.stat().st_size > 5000
    payload = json.loads(out.json.read_text())
    assert payload["figure"] == number and payload["headline"] and payload["data"]
