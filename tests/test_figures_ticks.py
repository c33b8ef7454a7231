"""Plain-text tick labels of log axes: the same labels as matplotlib's, without mathtext."""

from __future__ import annotations

import numpy as np
import pytest
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from figures.ticks import plain_log_tick_labels, plain_text


@pytest.mark.parametrize("label, text", [
    (r"$\mathdefault{10^{-4}}$", "10⁻⁴"),
    (r"$\mathdefault{10^{12}}$", "10¹²"),
    (r"$\mathdefault{2\times10^{3}}$", "2×10³"),
    (r"$\mathdefault{1}$", "1"),
    (r"$\mathdefault{-0.5}$", "−0.5"),
    (r"$\alpha$", r"$\alpha$"),          # anything else is left alone
])
def test_plain_text_spells_matplotlibs_log_labels_without_mathtext(label, text):
    assert plain_text(label) == text


def _log_figure():
    fig = Figure()
    FigureCanvasAgg(fig)
    ax = fig.add_subplot()
    ax.loglog([1e-3, 1e5], [1e-7, 1e2])
    return fig, ax


def _drawn_labels(axis):
    """{location: label} of the major ticks inside the view interval (the ones drawn)."""
    lo, hi = sorted(axis.get_view_interval())
    return {float(x): t.get_text() for x, t in zip(axis.get_majorticklocs(), axis.get_ticklabels())
            if lo <= x <= hi}


def test_log_axes_keep_matplotlibs_choice_of_labelled_ticks_in_plain_text():
    fig, ax = _log_figure()
    fig.canvas.draw()
    before = _drawn_labels(ax.yaxis)
    assert any(t.startswith("$") for t in before.values())  # matplotlib's own labels are mathtext
    plain_log_tick_labels(fig)
    plain_log_tick_labels(fig)                          # idempotent: nothing wrapped twice
    fig.canvas.draw()
    after = _drawn_labels(ax.yaxis)
    assert after == {x: plain_text(t) for x, t in before.items()}
    assert not any("$" in t for t in after.values()) and "10⁻⁶" in after.values()


@pytest.mark.parametrize("which", ["major", "minor"])
def test_in_view_locator_drops_only_the_ticks_outside_the_view(which):
    fig, ax = _log_figure()
    if which == "minor":  # over 9 decades matplotlib draws no minor ticks at all; over 3 it does
        ax.set_ylim(2.0, 3000.0)
    fig.canvas.draw()
    lo, hi = sorted(ax.yaxis.get_view_interval())
    get = ax.yaxis.get_majorticklocs if which == "major" else ax.yaxis.get_minorticklocs
    before = np.asarray(get())
    plain_log_tick_labels(fig)
    fig.canvas.draw()
    after = np.asarray(get())
    np.testing.assert_array_equal(after, before[(before >= lo) & (before <= hi)])
    assert after.size < before.size  # matplotlib's locator does return ticks outside the view


def test_figure_builders_draw_no_mathtext_tick_labels(tmp_path):
    from figures.exact_figures import bias_data, bias_figure

    fig = bias_figure(bias_data(horizons=np.arange(1, 6)))
    fig.canvas.draw()
    labels = [t.get_text() for ax in fig.axes for axis in (ax.xaxis, ax.yaxis)
              for t in axis.get_ticklabels() if axis.get_scale() == "log"]
    assert labels and not any("$" in t for t in labels)
