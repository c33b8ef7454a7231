"""Legibility of the exact-data figures and Fig. 7: what each figure claims to draw, no legend
over the data, no marker cut by the frame, no text outside the canvas.

Every check measures the figure as written (:func:`figures.output.write_figure`, layout fixed at
the PNG resolution :data:`figures.layout.SAVE_DPI`) in display pixels of that resolution.
"""

from __future__ import annotations

import numpy as np
import pytest
from matplotlib.collections import PolyCollection
from matplotlib.lines import Line2D
from matplotlib.text import Text

from figures import exact_figures as ef
from figures import heatmaps, layout, output

#: The MC figure's sample size here: enough for every checkpoint decade, small enough to be quick.
N_MC = 2000


@pytest.fixture(scope="module")
def mdp_pol():
    mdp = ef.default_mdp()
    return mdp, ef.default_policy(mdp)


@pytest.fixture(scope="module")
def mc(mdp_pol):
    return ef.mc_convergence_data(*mdp_pol, n=N_MC, rng=0, n_points=30)


def _build(name, mdp_pol, mc):
    """The figure ``name`` with its default options (smaller grids where it is slow)."""
    mdp, pol = mdp_pol
    if name == "mc_convergence":
        return ef.mc_convergence_figure(mc)
    if name == "tightness":
        return ef.tightness_figure(ef.tightness_data(mdp, pol, n_alpha=6, n_gamma=6))
    if name == "fig7":
        grid = heatmaps.heatmap_grid("fig7", alphas=heatmaps.default_alphas(30),
                                     gammas=heatmaps.default_gammas(30))
        return heatmaps.heatmap_figure(grid)
    return ef.EXACT_FIGURES[name].figure(ef.EXACT_FIGURES[name].data(mdp=mdp, policy=pol))


def _written(fig, tmp_path, name):
    output.write_figure(fig, tmp_path, name, formats=("png",))
    return fig


# ----------------------------------------------------------------------------------------
# geometry helpers (display pixels at SAVE_DPI)
# ----------------------------------------------------------------------------------------
#: Points per segment when a drawn line is checked against a legend box: at 40 points a segment
#: of the longest possible length (the canvas width, ~1700 px) is sampled every ~40 px, and every
#: legend here is taller than that is wide apart, so a line crossing a legend leaves a sample in it.
_SAMPLES_PER_SEGMENT = 40


def _drawn_points(line, ax, renderer):
    """Display coordinates of a line's vertices and of points along its segments, as drawn
    (points outside the axes frame dropped when the line is clipped to it)."""
    xy = line.get_transform().transform(np.asarray(line.get_xydata(), dtype=float))
    xy = xy[np.all(np.isfinite(xy), axis=1)]
    if line.get_linestyle() not in ("None", "", " ") and len(xy) > 1:
        t = np.linspace(0.0, 1.0, _SAMPLES_PER_SEGMENT)[:, None, None]
        xy = np.concatenate([xy, (xy[:-1] * (1 - t) + xy[1:] * t).reshape(-1, 2)])
    if line.get_clip_on():
        frame = ax.get_window_extent(renderer)
        xy = xy[frame.contains_points(xy) if hasattr(frame, "contains_points") else
                (xy[:, 0] >= frame.x0) & (xy[:, 0] <= frame.x1)
                & (xy[:, 1] >= frame.y0) & (xy[:, 1] <= frame.y1)]
    return xy


def _marker_radius_px(line, dpi):
    if line.get_marker() in (None, "", "None", " "):
        return 0.0
    return 0.5 * line.get_markersize() * dpi / 72.0


def _legends(fig):
    out = [ax.get_legend() for ax in fig.axes if ax.get_legend() is not None]
    return out + list(fig.legends)


def _covered_data(fig, renderer):
    """(legend text, line label) of every data point, line or marker a legend box covers."""
    hits = []
    for legend in _legends(fig):
        # shrunk by 1 px: a point on the legend's anti-aliased border is not covered by it
        box = legend.get_window_extent(renderer).padded(-1.0)
        for ax in fig.axes:
            for line in ax.lines:
                if not line.get_visible():
                    continue
                r = _marker_radius_px(line, fig.dpi)
                pts = _drawn_points(line, ax, renderer)
                inside = ((pts[:, 0] > box.x0 - r) & (pts[:, 0] < box.x1 + r)
                          & (pts[:, 1] > box.y0 - r) & (pts[:, 1] < box.y1 + r))
                if np.any(inside):
                    hits.append((legend.get_texts()[0].get_text(), line.get_label()))
    return hits


def _tick_label_ids(fig):
    ids = set()
    for ax in fig.axes:
        for axis in (ax.xaxis, ax.yaxis):
            for tick in axis.get_major_ticks() + axis.get_minor_ticks():
                ids.update((id(tick.label1), id(tick.label2)))
    return ids


def _clipped_texts(fig, renderer):
    """Every drawn text whose box leaves the canvas by more than 0.5 px (rounding of the
    measurement): titles, legend entries, contour labels one by one; tick labels and axis labels
    through each axis's drawn extent (matplotlib keeps label objects of ticks it does not draw,
    outside the view, so they are not checked one by one)."""
    canvas = fig.bbox
    ticks = _tick_label_ids(fig)
    boxes = [(t.get_text(), t.get_window_extent(renderer)) for t in fig.findobj(Text)
             if id(t) not in ticks and t.get_visible() and t.get_text().strip()
             and (t.axes is None or t.axes.get_visible())]
    boxes += [(f"{ax.get_label() or ax.get_title()} {axis.axis_name}-axis", axis.get_tightbbox(renderer))
              for ax in fig.axes if ax.get_visible() for axis in (ax.xaxis, ax.yaxis)]
    return [what for what, box in boxes if box is not None and (
        box.x0 < -0.5 or box.y0 < -0.5 or box.x1 > canvas.x1 + 0.5 or box.y1 > canvas.y1 + 0.5)]


LEGIBLE = ["mc_convergence", "mse_budget", "bias", "tightness", "fig7"]


@pytest.mark.parametrize("name", LEGIBLE)
def test_no_legend_overlaps_the_markers_and_no_text_is_clipped(name, mdp_pol, mc, tmp_path):
    fig = _written(_build(name, mdp_pol, mc), tmp_path, name)
    with layout.at_dpi(fig, layout.SAVE_DPI):
        renderer = fig.canvas.get_renderer()
        covered = _covered_data(fig, renderer)
        clipped = _clipped_texts(fig, renderer)
    assert not covered, (name, covered)
    assert not clipped, (name, clipped)


# ----------------------------------------------------------------------------------------
# mc_convergence
# ----------------------------------------------------------------------------------------
def test_mc_convergence_band_is_plus_minus_sqrt_var_over_n(mc, tmp_path):
    fig = _written(ef.mc_convergence_figure(mc), tmp_path, "mc")
    panels = [ax for ax in fig.axes if ax.get_visible()]
    assert len(panels) == len(mc.labels)
    for k, ax in enumerate(panels):
        [band] = [c for c in ax.collections if isinstance(c, PolyCollection)]
        verts = band.get_paths()[0].vertices
        sd = np.sqrt(mc.variance[k] / mc.n)
        bottom = ax.get_ylim()[0]
        # fill_between's outline visits every n twice: its top and bottom are the band's edges
        upper = np.array([verts[verts[:, 0] == x, 1].max() for x in mc.n])
        lower = np.array([verts[verts[:, 0] == x, 1].min() for x in mc.n])
        # drawn values are the data's float64 numbers (no arithmetic in between): 1e-12 relative
        np.testing.assert_allclose(upper, mc.bias_norm[k] + sd, rtol=1e-12)
        np.testing.assert_allclose(lower, np.maximum(mc.bias_norm[k] - sd, bottom), rtol=1e-12)
        np.testing.assert_allclose(mc.band_high[k], mc.bias_norm[k] + sd, rtol=1e-12)
        np.testing.assert_allclose(mc.band_low[k], np.maximum(mc.bias_norm[k] - sd, 0.0), rtol=1e-12)
    labels = [t.get_text() for lg in fig.legends for t in lg.get_texts()]
    assert any(r"\pm \sqrt{\mathrm{Var}/n}" in lab for lab in labels)


def test_mc_convergence_names_its_seed_once_and_has_no_empty_panel(mc, tmp_path):
    fig = _written(ef.mc_convergence_figure(mc), tmp_path, "mc")
    texts = [t.get_text() for t in fig.findobj(Text) if t.get_visible()]
    assert sum("seed" in t for t in texts) == 1
    assert all(ax.get_visible() for ax in fig.axes)
    assert len(fig.axes) == len(mc.labels)


# ----------------------------------------------------------------------------------------
# mse_budget
# ----------------------------------------------------------------------------------------
def test_mse_budget_has_at_most_six_series_per_panel(mdp_pol, tmp_path):
    data = ef.mse_budget_data(*mdp_pol)
    fig = _written(ef.mse_budget_figure(data), tmp_path, "mse")
    for ax in fig.axes:
        series = [ln for ln in ax.lines if ln.get_visible()]
        # a line with a marker but no line style is a dot chart: each of its points is a series
        count = sum(len(ln.get_xdata()) if ln.get_linestyle() in ("None", "") and ax is fig.axes[1]
                    else 1 for ln in series)
        assert count <= ef.MSE_MAX_SERIES_PER_PANEL == 6, (ax.get_title(), count)
    assert sum(ax.get_visible() for ax in fig.axes) >= 2  # small multiples, not one crowded panel


# ----------------------------------------------------------------------------------------
# bias
# ----------------------------------------------------------------------------------------
def _png(fig, tmp_path, name):
    from matplotlib.image import imread

    [path] = output.write_figure(fig, tmp_path, name, formats=("png",))
    return imread(path)


@pytest.mark.parametrize("where", ["as computed", "on the rounding level", "exactly zero"])
def test_bias_rounding_level_line_shows_beside_ugpomdp(mdp_pol, tmp_path, where):
    import dataclasses

    data = ef.bias_data(*mdp_pol)
    if where != "as computed":  # the worst cases: UGPOMDP's bias on the rounding level, or 0
        value = data.rounding_level if where == "on the rounding level" else 0.0
        data = dataclasses.replace(data, bias_ugpomdp=value)
    fig = ef.bias_figure(data)
    img = _png(fig, tmp_path, "bias")
    ax = fig.axes[0]
    with layout.at_dpi(fig, layout.SAVE_DPI):
        frame = ax.get_window_extent(fig.canvas.get_renderer()).frozen()  # pixels at SAVE_DPI
        y = ax.transData.transform((1.0, data.rounding_level))[1]
    assert y > frame.y0 + 5  # off the frame: 5 px = the frame (1 px) plus a marker's half height
    height = img.shape[0]
    # the 1-px dotted line straddles at most two pixel rows (anti-aliasing): take the darker one
    rows = [int(height - y - 0.5) + d for d in (-1, 0, 1)]
    cols = slice(int(frame.x0) + 3, int(frame.x1) - 3)  # inside the frame, off its 1-px edges
    dark = [np.mean(np.all(img[r, cols, :3] < 0.35, axis=1)) for r in rows]  # near-black pixels
    # a dotted line is dark on about half its length; 0.25 leaves room for the red markers on it
    # and for the GPOMDP curve crossing it, and fails if a red line is drawn over it
    assert max(dark) > 0.25, (where, dark)


# ----------------------------------------------------------------------------------------
# tightness and the notation of expectation
# ----------------------------------------------------------------------------------------
def _colorbar_axes(fig):
    return [ax for ax in fig.axes if hasattr(ax, "_colorbar")]


def test_tightness_colour_bars_have_at_least_five_labelled_ticks(mdp_pol, tmp_path):
    data = ef.tightness_data(*mdp_pol)  # the default 25 x 25 grid, as in the README
    fig = _written(ef.tightness_figure(data), tmp_path, "tightness")
    bars = _colorbar_axes(fig)
    assert len(bars) == 2
    for bar in bars:
        lo, hi = sorted(bar.get_ylim())
        ticks = [(v, t.get_text()) for v, t in zip(bar.get_yticks(), bar.get_yticklabels())
                 if lo * (1 - 1e-9) <= v <= hi * (1 + 1e-9) and t.get_text()]
        assert len(ticks) >= ef.MIN_COLORBAR_TICKS == 5, ticks
        assert len({t for _, t in ticks}) == len(ticks)  # no two ticks read the same


@pytest.mark.parametrize("lo, hi", [(0.0593, 0.0851), (0.111, 0.1232), (3e-4, 2.0), (0.9, 80.0)])
def test_colorbar_ticks_are_round_and_inside_the_range(lo, hi):
    t = ef.colorbar_ticks(lo, hi)
    assert t.size >= 5 and np.all((t >= lo) & (t <= hi))
    # round: at most three significant digits (0.112, 0.114, ...; 1e-12: float rounding of the
    # locator's multiples of its step)
    assert all(float(f"{v:.3g}") == pytest.approx(v, rel=1e-12) for v in t)
    assert np.all(np.diff(t) > 0)


#: E written as a plain letter before [ or \| (mathtext), i.e. not \mathbb{E} and not in a word.
_PLAIN_E = __import__("re").compile(r"(?<![A-Za-z{])E\s*(\[|\\\||\\\\\|)")


def _all_figures(mdp_pol, mc):
    from figures.learning_curves import learning_curves_figure

    out = {name: _build(name, mdp_pol, mc) for name in ef.EXACT_FIGURES}
    for kind in heatmaps.KINDS:
        out[kind] = heatmaps.heatmap_figure(heatmaps.heatmap_grid(
            kind, alphas=heatmaps.default_alphas(12), gammas=heatmaps.default_gammas(12)))
    x = np.arange(10.0)
    out["learning_curves"] = learning_curves_figure(
        [{"title": "t", "x": x, "J_star": 1.0, "curves": {"ugpomdp": {"mean": x, "low": x, "high": x}}}],
        ["ugpomdp"], title="learning curves")
    return out


def test_every_figure_writes_expectation_as_blackboard_e(mdp_pol, mc):
    plain, blackboard = [], 0
    for name, fig in _all_figures(mdp_pol, mc).items():
        for text in fig.findobj(Text):
            s = text.get_text()
            plain += [(name, s)] if _PLAIN_E.search(s) else []
            blackboard += s.count(r"\mathbb{E}")
    assert not plain, plain
    assert blackboard > 0  # the pattern is looked for in texts that do contain expectations


# ----------------------------------------------------------------------------------------
# Fig. 7
# ----------------------------------------------------------------------------------------
def test_fig7_diamonds_at_alpha_zero_lie_wholly_inside_the_frame(mdp_pol, mc, tmp_path):
    fig = _written(_build("fig7", mdp_pol, mc), tmp_path, "fig7")
    ax = fig.axes[0]
    [line] = [ln for ln in ax.lines if ln.get_color() == heatmaps.ARGMIN_COLOR]
    assert np.all(line.get_xdata() == 0.0)
    with layout.at_dpi(fig, layout.SAVE_DPI):
        renderer = fig.canvas.get_renderer()
        frame = ax.get_window_extent(renderer).frozen()
        x = ax.transData.transform(np.column_stack([line.get_xdata(), line.get_ydata()]))[:, 0]
        spine = ax.spines["left"].get_linewidth() * fig.dpi / 72.0
        # a diamond's half width plus half its edge line, in pixels
        half = (line.get_markersize() / 2 + line.get_markeredgewidth() / 2) * fig.dpi / 72.0
        # the line's black stroke (path effect) is 3.4 pt wide
        stroke = 3.4 / 2 * fig.dpi / 72.0
    # the markers and the stroked line clear the spine (its full width, not half: anti-aliasing)
    assert np.all(x - half >= frame.x0 + spine), (x[0] - half, frame.x0)
    assert np.all(x - stroke >= frame.x0 + spine)
