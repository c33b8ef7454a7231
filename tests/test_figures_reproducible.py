"""The figures are byte-for-byte reproducible: the same code draws the same PNG twice."""

from __future__ import annotations

import pytest

from figures.runner import run_figures


@pytest.mark.parametrize("name", ["fig1", "bias"])
def test_a_figure_drawn_twice_gives_the_same_png_bytes(tmp_path, name):
    a = run_figures(out=tmp_path / "a", only=[name], formats="png", grid=30)
    b = run_figures(out=tmp_path / "b", only=[name], formats="png", grid=30)
    pngs = sorted(p.name for p in a if str(p).endswith(".png"))
    assert pngs
    for f in pngs:
        assert (tmp_path / "a" / f).read_bytes() == (tmp_path / "b" / f).read_bytes(), f
