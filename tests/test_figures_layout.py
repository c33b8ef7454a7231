"""Tests of the fixed layout (:mod:`figures.layout`) and of the block-wise CSV writer.

The reference for "unchanged" is matplotlib's own constrained-layout draw of the same figure
(``savefig`` with the layout engine still in place), not anything computed by
:mod:`figures.layout`.
"""

from __future__ import annotations

import io

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp
from matplotlib.image import imread
from matplotlib.layout_engine import ConstrainedLayoutEngine

from figures import exact_figures as ef
from figures import heatmaps, layout, output

SMALL_ALPHAS = heatmaps.default_alphas(30)
SMALL_GAMMAS = heatmaps.default_gammas(30)


def _exact_figure(name):
    """An exact-data figure on the default MDP, with small grids and sample sizes."""
    mdp = ef.default_mdp()
    policy = ef.default_policy(mdp)
    if name == "tightness":
        data = ef.tightness_data(mdp, policy, n_alpha=4, n_gamma=4)
    elif name == "mc_convergence":
        data = ef.mc_convergence_data(mdp, policy, n=300, rng=0)
    else:
        data = ef.EXACT_FIGURES[name].data(mdp=mdp, policy=policy)
    return lambda: ef.EXACT_FIGURES[name].figure(data)


def _heatmap_figure(kind):
    grid = heatmaps.heatmap_grid(kind, alphas=SMALL_ALPHAS, gammas=SMALL_GAMMAS)
    return lambda: heatmaps.heatmap_figure(grid)


def _learning_curves_figure():
    """Four panels of learning curves with a figure legend below them (as the experiments draw)."""
    from figures.learning_curves import learning_curves_figure

    x = np.arange(40.0)
    panels = [{"title": f"instance {i}", "x": x, "J_star": 1.0,
               "curves": {lab: {"mean": np.sin(x / 7 + i + k), "low": np.sin(x / 7 + i + k) - 0.1,
                                "high": np.sin(x / 7 + i + k) + 0.1}
                          for k, lab in enumerate(("ugpomdp", "qpgt"))}} for i in range(4)]
    return learning_curves_figure(panels, ["ugpomdp", "qpgt"], title="learning curves")


EXACT_NAMES = tuple(ef.EXACT_FIGURES) + ("learning_curves",)
BUILDERS = {**{nm: _exact_figure(nm) for nm in ef.EXACT_FIGURES},
            "learning_curves": _learning_curves_figure,
            **{kind: _heatmap_figure(kind) for kind in heatmaps.KINDS}}


def _png_pixels(fig, **savefig_kwargs) -> np.ndarray:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", **savefig_kwargs)
    buf.seek(0)
    return imread(buf)


# ----------------------------------------------------------------------------------------
# the layout runs once, and what is drawn is what the constrained layout draws
# ----------------------------------------------------------------------------------------
@pytest.mark.parametrize("name", EXACT_NAMES)
def test_frozen_layout_png_is_pixel_identical_to_the_constrained_layout_png(name, tmp_path):
    reference = _png_pixels(BUILDERS[name](), dpi=layout.SAVE_DPI)  # matplotlib's own layout
    [png] = output.write_figure(BUILDERS[name](), tmp_path, name, formats=("png",))
    written = imread(png)
    assert written.shape == reference.shape
    # exact equality: every title, axis label, legend and axes box is where the automatic
    # placement put it (a pinned position off by a pixel changes anti-aliased pixels)
    assert np.array_equal(written, reference)


@pytest.mark.parametrize("name", ["bias", "mc_convergence", "fig1", "fig7"])
def test_write_figure_runs_the_layout_once_for_all_formats(name, tmp_path, monkeypatch):
    calls = []
    original = ConstrainedLayoutEngine.execute
    monkeypatch.setattr(ConstrainedLayoutEngine, "execute",
                        lambda self, fig: (calls.append(fig), original(self, fig))[1])
    fig = BUILDERS[name]()
    output.write_figure(fig, tmp_path, name, formats=("png", "pdf", "svg"))
    # heat maps fix their layout while they are built (the contour labels need the final axes
    # box), the exact figures on the first write; in both cases exactly once
    assert len(calls) == 1
    assert fig.get_layout_engine() is None and layout.is_frozen(fig)
    output.write_figure(fig, tmp_path, name + "_again", formats=("png",))
    assert len(calls) == 1


@pytest.mark.parametrize("name", ["tightness", "mse_budget", "fig2"])
def test_png_and_pdf_share_one_layout(name, tmp_path):
    fig = BUILDERS[name]()
    output.write_figure(fig, tmp_path, name, formats=("png",))
    boxes = [ax.get_position().bounds for ax in fig.axes]
    labels = [(ax.xaxis.label.get_position(), ax.yaxis.label.get_position()) for ax in fig.axes]
    titles = [ax.title.get_position() for ax in fig.axes]
    output.write_figure(fig, tmp_path, name, formats=("pdf",))
    assert [ax.get_position().bounds for ax in fig.axes] == boxes
    assert [(ax.xaxis.label.get_position(), ax.yaxis.label.get_position()) for ax in fig.axes] == labels
    assert [ax.title.get_position() for ax in fig.axes] == titles


# ----------------------------------------------------------------------------------------
# nothing clipped, nothing overlapping a neighbouring panel
# ----------------------------------------------------------------------------------------
def _drawn_extents(fig, renderer):
    """(what, bbox) of everything drawn outside the axes frames: each axes' tight box (its tick
    labels, axis labels, title and legend, as drawn) and the figure's own texts (suptitle)."""
    out = [(f"axes {ax.get_label() or i}", ax.get_tightbbox(renderer))
           for i, ax in enumerate(fig.axes) if ax.get_visible()]
    out += [(t.get_text(), t.get_window_extent(renderer)) for t in fig.texts
            if t.get_visible() and t.get_text().strip()]
    if getattr(fig, "_suptitle", None) is not None and fig._suptitle.get_text():
        out.append((fig._suptitle.get_text(), fig._suptitle.get_window_extent(renderer)))
    return out


def _outside(box, canvas, tol):
    return box.x0 < -tol or box.y0 < -tol or box.x1 > canvas.x1 + tol or box.y1 > canvas.y1 + tol


@pytest.mark.parametrize("name", sorted(BUILDERS))
def test_every_text_and_axes_lies_inside_the_canvas(name, tmp_path):
    fig = BUILDERS[name]()
    output.write_figure(fig, tmp_path, name, formats=("png",))
    with layout.at_dpi(fig, layout.SAVE_DPI):
        renderer = fig.canvas.get_renderer()
        extents = _drawn_extents(fig, renderer)
        # extents are floats measured by the renderer; 0.5 px allows for rounding only
        clipped = [(what, box) for what, box in extents if _outside(box, fig.bbox, 0.5)]
    assert len(extents) >= len([ax for ax in fig.axes if ax.get_visible()])
    assert not clipped, (name, clipped)


@pytest.mark.parametrize("name", ["tightness", "mc_convergence", "mse_budget", "fig6"])
def test_axis_and_tick_labels_stay_off_the_other_panels(name, tmp_path):
    fig = BUILDERS[name]()
    output.write_figure(fig, tmp_path, name, formats=("png",))
    with layout.at_dpi(fig, layout.SAVE_DPI):
        renderer = fig.canvas.get_renderer()
        frames = {ax: ax.get_window_extent(renderer) for ax in fig.axes if ax.get_visible()}
        for ax in frames:
            # the drawn tick labels and label of each axis, and the title
            boxes = [ax.xaxis.get_tightbbox(renderer), ax.yaxis.get_tightbbox(renderer)]
            if ax.title.get_text():
                boxes.append(ax.title.get_window_extent(renderer))
            for box in boxes:
                if box is None:
                    continue
                for other, frame in frames.items():
                    if other is not ax:
                        assert not box.overlaps(frame), (name, box, frame)


def test_a_layout_squeezed_to_zero_margins_is_caught(tmp_path):
    """The canvas check above can fail: with zero margins the y label leaves the canvas."""
    fig = BUILDERS["bias"]()
    fig.set_layout_engine(None)
    fig.subplots_adjust(left=0.0, right=1.0, bottom=0.0, top=1.0)
    output.write_figure(fig, tmp_path, "squeezed", formats=("png",))
    with layout.at_dpi(fig, layout.SAVE_DPI):
        renderer = fig.canvas.get_renderer()
        clipped = [what for what, box in _drawn_extents(fig, renderer) if _outside(box, fig.bbox, 0.5)]
        assert fig.axes[0].yaxis.label.get_window_extent(renderer).x1 < 0.5  # left of the canvas
    assert clipped


def test_freeze_layout_leaves_a_figure_it_cannot_measure_alone():
    class NotAFigure:
        canvas = None

    assert layout.freeze_layout(NotAFigure()) is False
    assert not layout.is_frozen(NotAFigure())


# ----------------------------------------------------------------------------------------
# CSV: the block-wise writer produces np.savetxt's bytes
# ----------------------------------------------------------------------------------------
def _savetxt_bytes(arr, fmt, header):
    buf = io.BytesIO()
    np.savetxt(buf, arr, delimiter=",", fmt=fmt, header=header, comments="")
    return buf.getvalue()


_tables = st.one_of(
    hnp.arrays(np.float64, hnp.array_shapes(min_dims=2, max_dims=2, max_side=7),
               elements=st.floats(allow_nan=True, allow_infinity=True, width=64)),
    hnp.arrays(np.int64, hnp.array_shapes(min_dims=1, max_dims=2, max_side=7),
               elements=st.integers(-10**12, 10**12)),
)


@given(table=_tables, fmt=st.sampled_from(["%.17g", "%.6e", "%g"]), with_header=st.booleans())
def test_write_csv_writes_the_bytes_of_numpy_savetxt(tmp_path_factory, table, fmt, with_header):
    out = tmp_path_factory.mktemp("csv")
    cols = 1 if table.ndim == 1 else table.shape[1]
    header = [f"c{j}" for j in range(cols)] if with_header else None
    [path] = output.write_csv(out, "t", table, header=header, fmt=fmt)
    expected = _savetxt_bytes(table[:, None] if table.ndim == 1 else table, fmt,
                              ",".join(header) if header else "")
    assert path.read_bytes() == expected


def test_write_csv_is_exact_across_block_boundaries(tmp_path):
    rng = np.random.default_rng(3)
    table = rng.lognormal(0.0, 5.0, size=(output.CSV_BLOCK_ROWS * 2 + 3, 3))
    [path] = output.write_csv(tmp_path, "big", table, header=("gamma", "alpha", "value"),
                              fmt="%.17g")
    assert path.read_bytes() == _savetxt_bytes(table, "%.17g", "gamma,alpha,value")
    # the default format (shortest repr) round-trips float64 exactly, across block boundaries
    [path] = output.write_csv(tmp_path, "big", table, header=("gamma", "alpha", "value"))
    np.testing.assert_array_equal(np.loadtxt(path, delimiter=",", skiprows=1), table)
