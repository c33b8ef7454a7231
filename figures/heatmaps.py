r"""Heat maps of Figs. 1, 2, 6 and 7: :math:`\nu` and :math:`\nu\,\mathbb{E}[H]` over (alpha, gamma).

Section 4.2 and Remark 10 of the paper plot, with :math:`G = r_{\max} = 1`,

* Fig. 1 -- :math:`\nu` of alpha-UGPOMDP, :math:`f_1(\gamma^\alpha)` (eqs. 29, 30);
* Fig. 2 -- :math:`\nu\,\mathbb{E}[H]` of alpha-UGPOMDP with :math:`\mathbb{E}[H] = 1/(1-\gamma^{1-\alpha})`
  (Lemma 2), the :math:`\alpha`-dependent factor of the sample complexity (50);
* Fig. 6 -- :math:`\nu` of alpha-QPGT, :math:`f_2(\gamma^\alpha)/(1-\gamma)^2` (eqs. 29, 31);
* Fig. 7 -- :math:`\nu\,\mathbb{E}[H]` of alpha-QPGT.

:func:`heatmap_grid` returns the data (no plotting); :func:`heatmap_figure` builds a
``matplotlib.figure.Figure`` on the Agg canvas (no pyplot state).  All values come from
:mod:`upg_theory.bounds`, so they are finite and accurate on the whole grid, including the
``alpha = 0`` column and rows with gamma close to 1.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Sequence

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.colors import LogNorm
from matplotlib.figure import Figure

from upg_theory import bounds

from .output import write_csv, write_data, write_figure
from .layout import SAVE_DPI, at_dpi, freeze_layout
from .ticks import plain_log_tick_labels, superscript

__all__ = [
    "KINDS",
    "DEFAULT_N",
    "MARKED_GAMMAS",
    "HeatmapGrid",
    "PaperFigure",
    "PAPER_FIGURES",
    "default_alphas",
    "default_gammas",
    "heatmap_values",
    "argmin_alpha",
    "heatmap_grid",
    "heatmap_figure",
    "generate_paper_figures",
]

#: Figure kinds, named after the paper's figure numbers.
KINDS = ("fig1", "fig2", "fig6", "fig7")
#: Default number of grid points on each axis.
DEFAULT_N = 200
#: Rows marked on every figure: gamma = 0.95 (white, Pendulum) and gamma = 0.99 (red, Acrobot).
MARKED_GAMMAS = ((0.95, "white"), (0.99, "red"))

_ESTIMATOR = {"fig1": "alpha_ugpomdp", "fig2": "alpha_ugpomdp", "fig6": "alpha_qpgt", "fig7": "alpha_qpgt"}
_WITH_HORIZON = {"fig2", "fig7"}
_TITLES = {
    "fig1": r"Fig. 1: $\nu$ of $\alpha$-UGPOMDP, $f_1(\gamma^\alpha)$, eqs. (29)-(30)",
    "fig2": r"Fig. 2: $\nu\,\mathbb{{E}}[H]$ of $\alpha$-UGPOMDP, eqs. (29)-(30), (50); {eh}",
    "fig6": r"Fig. 6: $\nu$ of $\alpha$-QPGT, $f_2(\gamma^\alpha)/(1-\gamma)^2$, eqs. (29), (31)",
    "fig7": r"Fig. 7: $\nu\,\mathbb{{E}}[H]$ of $\alpha$-QPGT, eqs. (29), (31), (50); {eh}",
}
_EH_TEXT = {
    "lemma": r"$\mathbb{E}[H]=1/(1-\gamma^{1-\alpha})$ (Lemma 2)",
    "corollary3": r"$\mathbb{E}[H]$ as in the proof of Cor. 3",
    "sampled": r"$\mathbb{E}[H]$ = expected pairs visited",
}
# dense alpha grid used to locate the global minimiser before refinement
_SEARCH_ALPHAS = np.linspace(0.0, 1.0, 4001)[:-1]
# relative improvement below which a refined minimum counts as a tie with the grid minimum
# (the objective is evaluated to a few ulp, ~1e-15 relative)
_TIE_RTOL = 1e-14


# ----------------------------------------------------------------------------------------
# data
# ----------------------------------------------------------------------------------------
@dataclass(frozen=True)
class HeatmapGrid:
    r"""Data of one heat map.

    Attributes
    ----------
    kind : str
        One of :data:`KINDS`.
    alphas : ndarray, shape (nx,)
        Increasing values of :math:`\alpha` in [0, 1) (x axis).
    gammas : ndarray, shape (ny,)
        Increasing values of :math:`\gamma` in [0, 1) (y axis).
    values : ndarray, shape (ny, nx)
        ``values[i, j]`` is the plotted quantity at ``(alphas[j], gammas[i])``.
    title : str
        Mathtext title naming the equations.
    quantity : str
        Mathtext label of the plotted quantity (colour bar).
    eh_convention : str
        Convention of :math:`\mathbb{E}[H]` (see :func:`upg_theory.bounds.expected_horizon`).
    argmin_alpha : ndarray, shape (ny,), or None
        For figs 2 and 7: the global minimiser over :math:`\alpha \in [0, 1)` of
        :math:`\nu\,\mathbb{E}[H]` at each gamma (refined beyond the grid).
    argmin_value : ndarray, shape (ny,), or None
        The minimum value at ``argmin_alpha``.
    """

    kind: str
    alphas: np.ndarray
    gammas: np.ndarray
    values: np.ndarray
    title: str
    quantity: str
    eh_convention: str = "lemma"
    argmin_alpha: np.ndarray | None = field(default=None)
    argmin_value: np.ndarray | None = field(default=None)


def default_alphas(n: int = DEFAULT_N) -> np.ndarray:
    """``n`` equally spaced values of alpha in [0, 1) (0 included, 1 excluded), as in the paper's x axis."""
    n = _check_count(n, "n")
    return np.linspace(0.0, 1.0, n + 1)[:-1]


def default_gammas(n: int = DEFAULT_N, stop: float = 0.999) -> np.ndarray:
    """``n`` equally spaced values of gamma in [0.9, ``stop``], as in the paper's y axis (0.9 to 1)."""
    n = _check_count(n, "n")
    if not (0.9 < stop < 1.0):
        raise ValueError(f"stop must lie in (0.9, 1); got {stop!r}")
    return np.linspace(0.9, stop, n)


def _check_count(n, name):
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 1:
        raise ValueError(f"{name} must be a positive integer; got {n!r}")
    return int(n)


def _check_kind(kind):
    if kind not in KINDS:
        raise ValueError(f"kind must be one of {', '.join(KINDS)}; got {kind!r}")
    return kind


def _check_axis(values, name):
    arr = np.asarray(values, dtype=np.float64)
    if arr.ndim != 1 or arr.size == 0:
        raise ValueError(f"{name} must be a non-empty 1-D array; got shape {arr.shape}")
    if not np.all(np.isfinite(arr)) or np.any(arr < 0.0) or np.any(arr >= 1.0):
        raise ValueError(f"{name} must lie in [0, 1)")
    if arr.size > 1 and np.any(np.diff(arr) <= 0.0):
        raise ValueError(f"{name} must be strictly increasing")
    return arr


def _check_convention(eh_convention):
    if eh_convention not in bounds.HORIZON_CONVENTIONS:
        raise ValueError(f"eh_convention must be one of {', '.join(bounds.HORIZON_CONVENTIONS)}; "
                         f"got {eh_convention!r}")
    return eh_convention


def _quantity(kind, gammas, alphas, eh_convention):
    """The plotted quantity, broadcast over ``gammas`` and ``alphas`` (G = r_max = 1)."""
    est = _ESTIMATOR[kind]
    val = bounds.nu(est, gammas, alpha=alphas, G2=1.0, r_max=1.0)
    if kind in _WITH_HORIZON:
        val = val * bounds.expected_horizon(est, gammas, alpha=alphas, convention=eh_convention)
    return np.asarray(val, dtype=np.float64)


def heatmap_values(kind, alphas, gammas, eh_convention="lemma") -> np.ndarray:
    r"""Values of a heat map on the grid, shape ``(len(gammas), len(alphas))``.

    Fig. 1: :math:`f_1(\gamma^\alpha)`; Fig. 2: :math:`f_1(\gamma^\alpha)\,\mathbb{E}[H]`;
    Fig. 6: :math:`f_2(\gamma^\alpha)/(1-\gamma)^2`; Fig. 7: :math:`f_2(\gamma^\alpha)\,\mathbb{E}[H]/(1-\gamma)^2`
    (eq. 29 with :math:`G = r_{\max} = 1`; :math:`\mathbb{E}[H]` from
    :func:`upg_theory.bounds.expected_horizon` with ``eh_convention``).

    Parameters
    ----------
    kind : {"fig1", "fig2", "fig6", "fig7"}
    alphas, gammas : array_like, 1-D
        Strictly increasing values in [0, 1).
    eh_convention : {"lemma", "corollary3", "sampled"}, default "lemma"
        Only used by figs 2 and 7.

    Returns
    -------
    ndarray, shape (ny, nx)
    """
    _check_kind(kind)
    _check_convention(eh_convention)
    a = _check_axis(alphas, "alphas")
    g = _check_axis(gammas, "gammas")
    return _quantity(kind, g[:, None], a[None, :], eh_convention)


def _golden_section(fun, lo, hi, xatol):
    """Vectorised golden-section minimisation of ``fun`` on each interval ``[lo_i, hi_i]``."""
    invphi = (math.sqrt(5.0) - 1.0) / 2.0
    a, b = lo.astype(np.float64).copy(), hi.astype(np.float64).copy()
    width = float(np.max(b - a)) if a.size else 0.0
    n_iter = 0 if width <= xatol else int(math.ceil(math.log(xatol / width) / math.log(invphi)))
    for _ in range(n_iter):
        c = b - invphi * (b - a)
        d = a + invphi * (b - a)
        left = fun(c) <= fun(d)
        b = np.where(left, d, b)
        a = np.where(left, a, c)
    return 0.5 * (a + b)


def argmin_alpha(kind, gammas, eh_convention="lemma", alphas=None, xatol=1e-12):
    r"""Global minimiser over :math:`\alpha\in[0,1)` of :math:`\nu\,\mathbb{E}[H]` at each gamma.

    The minimum is located on a dense grid (4000 points of [0, 1) together with ``alphas``),
    which guards against local minima, and then refined by golden-section search on the two
    grid cells around the grid minimiser.  The refined point is kept only if it is not worse
    than the best grid point beyond rounding (so a boundary minimum at ``alpha = 0`` is returned
    exactly).
    Near the minimum the objective is flat to rounding within :math:`\sim10^{-8}` in alpha, which
    bounds the attainable accuracy of the minimiser (not of the minimum value).

    Parameters
    ----------
    kind : {"fig2", "fig7"}
    gammas : array_like, 1-D
        Values of gamma in [0, 1).
    eh_convention : {"lemma", "corollary3", "sampled"}, default "lemma"
    alphas : array_like, optional
        Extra grid points to include in the search.
    xatol : float, default 1e-12
        Width of the final golden-section interval.

    Returns
    -------
    alpha_star : ndarray, shape (ny,)
    value_star : ndarray, shape (ny,)
    """
    _check_kind(kind)
    if kind not in _WITH_HORIZON:
        raise ValueError(f"argmin_alpha is defined for fig2 and fig7 only; got {kind!r}")
    _check_convention(eh_convention)
    g = _check_axis(gammas, "gammas")
    grid = _SEARCH_ALPHAS if alphas is None else np.union1d(_SEARCH_ALPHAS, _check_axis(alphas, "alphas"))
    vals = _quantity(kind, g[:, None], grid[None, :], eh_convention)
    idx = np.argmin(vals, axis=1)
    best_a, best_v = grid[idx], vals[np.arange(g.size), idx]
    lo = grid[np.maximum(idx - 1, 0)]
    hi = np.where(idx + 1 < grid.size, grid[np.minimum(idx + 1, grid.size - 1)], 0.5 * (grid[-1] + 1.0))
    refined = _golden_section(lambda a: _quantity(kind, g, a, eh_convention), lo, hi, xatol)
    refined_v = _quantity(kind, g, refined, eh_convention)
    # keep the refined point only if it is better beyond rounding (ties favour the grid point,
    # so a boundary minimum at alpha = 0 is not displaced by a 1e-9 rounding artefact)
    better = refined_v < best_v * (1.0 - _TIE_RTOL)
    return np.where(better, refined, best_a), np.where(better, refined_v, best_v)


def heatmap_grid(kind, alphas=None, gammas=None, eh_convention="lemma") -> HeatmapGrid:
    r"""Data of Fig. 1, 2, 6 or 7 (with :math:`G = r_{\max} = 1`, as in Section 4.2).

    Parameters
    ----------
    kind : {"fig1", "fig2", "fig6", "fig7"}
    alphas : array_like, optional
        x axis; default :func:`default_alphas` (alpha in [0, 1)).
    gammas : array_like, optional
        y axis; default :func:`default_gammas` (gamma from 0.9 to 0.999).
    eh_convention : {"lemma", "corollary3", "sampled"}, default "lemma"
        Expected horizon of figs 2 and 7: ``"lemma"`` is the paper's
        :math:`1/(1-\gamma^{1-\alpha})` (Lemma 2); ``"sampled"`` is the true expected number of
        state-action pairs visited by Algorithms 6 / 7.

    Returns
    -------
    HeatmapGrid
        With ``argmin_alpha``/``argmin_value`` filled for figs 2 and 7.
    """
    _check_kind(kind)
    _check_convention(eh_convention)
    a = default_alphas() if alphas is None else _check_axis(alphas, "alphas")
    g = default_gammas() if gammas is None else _check_axis(gammas, "gammas")
    values = _quantity(kind, g[:, None], a[None, :], eh_convention)
    if kind in _WITH_HORIZON:
        title = _TITLES[kind].format(eh=_EH_TEXT[eh_convention])
        quantity = r"$\nu\,\mathbb{E}[H]$"
        am, av = argmin_alpha(kind, g, eh_convention, alphas=a)
    else:
        title = _TITLES[kind]
        quantity = r"$\nu$"
        am = av = None
    return HeatmapGrid(kind=kind, alphas=a, gammas=g, values=values, title=title, quantity=quantity,
                       eh_convention=eh_convention, argmin_alpha=am, argmin_value=av)


# ----------------------------------------------------------------------------------------
# figure
# ----------------------------------------------------------------------------------------
def _sci_label(value):
    """Contour label ``m×10ᵉ`` in plain text (no mathtext parsing), two significant digits.

    The mantissa is rounded before the exponent is fixed, so 9.99e3 reads ``1.0×10⁴``, never
    ``10.0×10³``; a whole mantissa drops its ``.0`` (``2×10⁵``).
    """
    exponent = int(math.floor(math.log10(value)))
    mantissa = round(value / 10.0**exponent, 1)
    if mantissa >= 10.0:
        mantissa, exponent = mantissa / 10.0, exponent + 1
    text = f"{mantissa:.0f}" if mantissa == int(mantissa) else f"{mantissa:.1f}"
    return f"{text}×10{superscript(exponent)}"


def round_levels(vmin: float, vmax: float, n: int) -> np.ndarray:
    """At most ``n`` contour levels strictly inside (vmin, vmax) at round numbers 1, 2, 5 x 10^k.

    When more round numbers fit than ``n``, every k-th is kept (evenly spread on the log scale);
    with fewer than two, the levels fall back to ``n`` log-spaced values.
    """
    lo, hi = math.floor(math.log10(vmin)), math.ceil(math.log10(vmax))
    cands = np.array([m * 10.0**e for e in range(lo, hi + 1) for m in (1.0, 2.0, 5.0)])
    inside = cands[(cands > vmin * (1 + 1e-9)) & (cands < vmax * (1 - 1e-9))]
    if inside.size < 2:
        return np.geomspace(vmin, vmax, n + 2)[1:-1]
    step = max(1, math.ceil(inside.size / n))
    return inside[::step]


#: Colour of the arg-min curve of figs 2 and 7 (drawn with a black edge, so it shows on any colour).
ARGMIN_COLOR = "orange"
#: Font size of the contour labels (points).
CONTOUR_LABEL_SIZE = 6
# gap (points) kept between a contour label and the frame of the axes (2 px at 100 dpi)
_LABEL_MARGIN_PT = 1.44


def _segments(path):
    """The connected pieces of a contour path, as arrays of vertices (data coordinates)."""
    verts, codes = path.vertices, path.codes
    if codes is None:
        return [verts]
    starts = np.flatnonzero(codes == path.MOVETO)
    bounds = list(starts) + [len(verts)]
    return [verts[a:b] for a, b in zip(bounds[:-1], bounds[1:]) if b - a >= 2]


def _overlaps(x, y, hx, hy, box) -> np.ndarray:
    """Whether the boxes centred at (x, y) with half sizes (hx, hy) overlap the Bbox ``box``."""
    return (x + hx > box.x0) & (x - hx < box.x1) & (y + hy > box.y0) & (y - hy < box.y1)


def _label_positions(fig, ax, cs, fmt, avoid=()):
    """One point per contour level where the label, rotated along the line, lies inside the axes.

    The automatic placement of :meth:`matplotlib.axes.Axes.clabel` ignores the frame, so labels of
    lines near the top of Figs. 1, 2, 6, 7 were cut. Here every vertex of a level's line is a
    candidate; the label's rotated extent (from the renderer) must fit inside the axes with a small
    margin and must not overlap the boxes in ``avoid`` (e.g. the legend). Among the fitting
    vertices the one closest to a staggered target (30 %, 50 % or 70 % of the width, cycling
    through the levels) is chosen, so labels of neighbouring lines do not stack. A level with no
    fitting vertex is left unlabelled.
    """
    renderer = fig.canvas.get_renderer()
    frame = ax.get_window_extent(renderer)
    margin = _LABEL_MARGIN_PT * fig.dpi / 72.0
    positions = []
    for k, (level, path) in enumerate(zip(cs.levels, cs.get_paths())):
        probe = ax.text(0.0, 0.0, fmt(level), fontsize=CONTOUR_LABEL_SIZE)
        ext = probe.get_window_extent(renderer)
        probe.remove()
        target_x = frame.x0 + (0.3, 0.5, 0.7)[k % 3] * frame.width
        best = None
        for seg in _segments(path):
            pix = ax.transData.transform(seg)
            d = np.gradient(pix, axis=0)
            ang = np.arctan2(d[:, 1], d[:, 0])
            c, s_ = np.abs(np.cos(ang)), np.abs(np.sin(ang))
            hx = (ext.width * c + ext.height * s_) / 2 + margin
            hy = (ext.width * s_ + ext.height * c) / 2 + margin
            x, y = pix[:, 0], pix[:, 1]
            ok = (x - hx >= frame.x0) & (x + hx <= frame.x1) & (y - hy >= frame.y0) & (y + hy <= frame.y1)
            for box in avoid:
                ok &= ~_overlaps(x, y, hx, hy, box)
            if not np.any(ok):
                continue
            idx = np.flatnonzero(ok)
            j = idx[np.argmin(np.abs(x[idx] - target_x))]
            dist = abs(x[j] - target_x)
            if best is None or dist < best[0]:
                best = (dist, tuple(seg[j]))
        if best is not None:
            positions.append((float(level), best[1]))
    return positions


def _draw_contours(fig, ax, a, g, v, levels):
    """Black contour lines with labels placed inside the frame (see :func:`_label_positions`).

    The layout is fixed first (:func:`figures.layout.freeze_layout`, at the resolution of the
    PNG file), so the labels are placed on exactly the axes box every file is drawn with.
    """
    cs = ax.contour(a, g, v, levels=levels, colors="black", linewidths=0.6)
    cs.set_in_layout(False)  # inside the axes; keeps the layout pass below cheap
    with at_dpi(fig, SAVE_DPI):
        freeze_layout(fig)  # fixes the axes' pixel box before labels are placed
        legend = ax.get_legend()
        avoid = [legend.get_window_extent(fig.canvas.get_renderer())] if legend is not None else []
        placed = _label_positions(fig, ax, cs, _sci_label, avoid)
        if placed:
            # the gap cut into each line is measured in pixels: 5 px at 100 dpi, as before
            ax.clabel(cs, levels=[lv for lv, _ in placed], manual=[xy for _, xy in placed],
                      fmt=_sci_label, fontsize=CONTOUR_LABEL_SIZE, inline=True,
                      inline_spacing=5.0 * SAVE_DPI / 100.0)
    return cs


def heatmap_figure(grid: HeatmapGrid, figsize=(6.4, 4.8), n_contours: int = 8) -> Figure:
    r"""Matplotlib figure of a heat map (Agg canvas, no pyplot).

    Log colour scale with a labelled colour bar, black contour lines at log-spaced levels, the
    rows :math:`\gamma = 0.95` (white) and :math:`\gamma = 0.99` (red) marked when inside the
    grid, and for figs 2 / 7 the curve of the minimising alpha.

    Parameters
    ----------
    grid : HeatmapGrid
        At least 2 x 2 points.
    figsize : tuple of float, default (6.4, 4.8)
    n_contours : int, default 8
        Number of contour levels.

    Returns
    -------
    matplotlib.figure.Figure
    """
    if not isinstance(grid, HeatmapGrid):
        raise ValueError(f"grid must be a HeatmapGrid; got {type(grid).__name__}")
    a, g, v = grid.alphas, grid.gammas, grid.values
    if a.size < 2 or g.size < 2:
        raise ValueError("grid must have at least 2 alphas and 2 gammas to be drawn")
    if not np.all(np.isfinite(v)) or np.any(v <= 0.0):
        raise ValueError("grid values must be finite and positive for a log colour scale")
    fig = Figure(figsize=figsize, layout="constrained")
    FigureCanvasAgg(fig)
    ax = fig.add_subplot()
    vmin, vmax = float(v.min()), float(v.max())
    if vmax <= vmin:
        vmax = vmin * (1.0 + 1e-12)
    norm = LogNorm(vmin=vmin, vmax=vmax)
    mesh = ax.pcolormesh(a, g, v, norm=norm, shading="nearest", cmap="viridis", rasterized=True)
    mesh.set_in_layout(False)  # inside the axes by construction; its bounding box is costly to compute
    cbar = fig.colorbar(mesh, ax=ax)
    cbar.set_label(grid.quantity + r"  ($G = r_{\max} = 1$)")
    edge = 0.01 * (g[-1] - g[0])     # a line within 1% of the range would lie on the frame
    for gm, color in MARKED_GAMMAS:
        if g[0] + edge < gm < g[-1] - edge:
            ax.axhline(gm, color=color, linewidth=1.4, linestyle="--", label=rf"$\gamma = {gm}$")
    if grid.argmin_alpha is not None:
        _draw_argmin(ax, grid.argmin_alpha, g)
    ax.set_xlabel(r"$\alpha$")
    ax.set_ylabel(r"$\gamma$")
    margin = _left_margin(grid, a)
    if margin > 0:
        ax.set_facecolor("0.85")  # the strip alpha < 0 (no data) in grey, not white
    ax.set_xlim(a[0] - margin, a[-1])
    ax.set_ylim(g[0], g[-1])
    ax.set_title(grid.title, fontsize=8)
    handles, labels = ax.get_legend_handles_labels()
    if handles:   # below the axes: it never covers the data, the arg-min curve or its markers
        ax.legend(handles, labels, loc="upper center", bbox_to_anchor=(0.5, -0.12),
                  ncols=len(handles), fontsize=7, facecolor="0.6", framealpha=1.0)  # grey: the
        # white gamma = 0.95 line shows on it
    plain_log_tick_labels(fig)  # before the layout is fixed: the tick labels set its margins
    if vmax > vmin * (1.0 + 1e-9):
        _draw_contours(fig, ax, a, g, v, round_levels(vmin, vmax, n_contours))
    return fig


#: Room left of alpha = 0 when the arg-min curve lies on that edge, as a fraction of the alpha
#: range: 2.5 % of an axes ~4.7 in wide is ~8 pt, more than a diamond's half width with its
#: edge (3.4 pt) plus the black stroke of the line (1.7 pt), so curve and markers clear the spine.
ARGMIN_EDGE_MARGIN = 0.025


def _left_margin(grid, a) -> float:
    """Extra alpha range left of ``a[0]`` (0 unless the arg-min curve lies on the left edge)."""
    if grid.argmin_alpha is None or not np.all(grid.argmin_alpha <= a[0]):
        return 0.0
    return ARGMIN_EDGE_MARGIN * float(a[-1] - a[0])


def _draw_argmin(ax, alpha_star, g):
    """The minimising alpha per gamma, on top of the frame, with black-edged markers.

    On Fig. 7 the minimiser is alpha = 0 for every gamma, the left edge of the grid: the axes then
    start :data:`ARGMIN_EDGE_MARGIN` of the alpha range left of 0 (the strip alpha < 0 shows the
    axes' grey background: no data), so the curve and its diamonds lie wholly inside the frame,
    clear of the spine, drawn above everything else.
    """
    from matplotlib import patheffects

    on_edge = bool(np.all(alpha_star == 0.0))
    label = r"$\arg\min_{\alpha}\ \nu\,\mathbb{E}[H]$" + (r" ($\alpha = 0$ for every $\gamma$)" if on_edge else "")
    step = max(1, len(g) // 8)
    ax.plot(alpha_star, g, color=ARGMIN_COLOR, linewidth=2.0, marker="D", markersize=6,
            markeredgecolor="black", markeredgewidth=0.8, markevery=(step // 2, step),
            solid_capstyle="butt", clip_on=False, zorder=6, label=label,
            path_effects=[patheffects.Stroke(linewidth=3.4, foreground="black"), patheffects.Normal()])


# ----------------------------------------------------------------------------------------
# registry
# ----------------------------------------------------------------------------------------
@dataclass(frozen=True)
class PaperFigure:
    """A paper figure that can be generated by name.

    Attributes
    ----------
    name : str
        Registry key (``"fig1"`` ...).
    kind : str
        Kind passed to :func:`heatmap_grid`.
    caption : str
        The paper's caption.
    equations : str
        The equations the values come from.
    """

    name: str
    kind: str
    caption: str
    equations: str

    def grid(self, alphas=None, gammas=None, eh_convention="lemma") -> HeatmapGrid:
        """Data of this figure (see :func:`heatmap_grid`)."""
        return heatmap_grid(self.kind, alphas=alphas, gammas=gammas, eh_convention=eh_convention)

    def figure(self, alphas=None, gammas=None, eh_convention="lemma") -> Figure:
        """Matplotlib figure of this figure (see :func:`heatmap_figure`)."""
        return heatmap_figure(self.grid(alphas=alphas, gammas=gammas, eh_convention=eh_convention))


#: Registry of the paper's heat maps, by name.
PAPER_FIGURES = {
    "fig1": PaperFigure("fig1", "fig1", "Variance of alpha-UGPOMDP", "(29), (30)"),
    "fig2": PaperFigure("fig2", "fig2", "Sample complexity of alpha-UGPOMDP", "(29), (30), (50), Lemma 2"),
    "fig6": PaperFigure("fig6", "fig6", "Variance of alpha-QPGT", "(29), (31)"),
    "fig7": PaperFigure("fig7", "fig7", "Sample complexity of alpha-QPGT", "(29), (31), (50), Lemma 2"),
}


def axis_grid(n: int, low: float, high: float, include_high: bool, name: str) -> np.ndarray:
    """``n`` equally spaced points on ``[low, high]`` (or ``[low, high)``), validated.

    Raises ``ValueError`` naming ``name`` unless ``0 <= low < high <= 1`` (``high < 1`` for gamma
    and whenever the end point is included: the formulas are singular at 1).
    """
    n = _check_count(n, "n")
    low, high = float(low), float(high)
    if not (0.0 <= low < high <= 1.0) or (include_high and high >= 1.0):
        end = "1)" if include_high else "1]"
        raise ValueError(f"{name} range ({low:g}, {high:g}) must satisfy 0 <= low < high, within [0, {end}")
    if include_high:
        return np.linspace(low, high, n)
    return np.linspace(low, high, n + 1)[:-1]


def generate_paper_figures(out_dir, names: Sequence[str] | None = None, formats=("png", "pdf"),
                           n_alpha: int = DEFAULT_N, n_gamma: int = DEFAULT_N, eh_convention="lemma",
                           data: bool = True, alpha_range=(0.0, 1.0),
                           gamma_range=(0.9, 0.999)) -> list[Path]:
    """Build and write paper figures (image files plus their data as NPZ and CSV).

    Files per figure ``<stem>`` (``<name>``, or ``<name>_<eh_convention>`` for figs 2 / 7 with a
    non-default convention): ``<stem>.<fmt>`` for each format and, with ``data=True``,
    ``<stem>.npz`` (alphas, gammas, values[, argmin_alpha, argmin_value]) and ``<stem>.csv``
    (long format: gamma, alpha, value).

    Parameters
    ----------
    out_dir : str or os.PathLike
    names : sequence of str, optional
        Keys of :data:`PAPER_FIGURES`; default all.
    formats : sequence of str, default ("png", "pdf")
    n_alpha, n_gamma : int, default :data:`DEFAULT_N`
    eh_convention : {"lemma", "corollary3", "sampled"}, default "lemma"
    data : bool, default True
    alpha_range : (low, high), default (0, 1)
        The x axis, ``[low, high)`` (1 excluded: alpha < 1).
    gamma_range : (low, high), default (0.9, 0.999)
        The y axis, ``[low, high]`` with ``high < 1``.

    Returns
    -------
    list of pathlib.Path
        Every file written.
    """
    names = list(PAPER_FIGURES) if names is None else list(names)
    for nm in names:
        if nm not in PAPER_FIGURES:
            raise ValueError(f"unknown figure {nm!r}; choose from {', '.join(PAPER_FIGURES)}")
    _check_convention(eh_convention)
    alphas = axis_grid(n_alpha, *alpha_range, include_high=False, name="alpha")
    gammas = axis_grid(n_gamma, *gamma_range, include_high=True, name="gamma")
    written: list[Path] = []
    for nm in names:
        spec = PAPER_FIGURES[nm]
        grid = spec.grid(alphas=alphas, gammas=gammas, eh_convention=eh_convention)
        stem = nm if (eh_convention == "lemma" or spec.kind not in _WITH_HORIZON) else f"{nm}_{eh_convention}"
        fig = heatmap_figure(grid)
        written += write_figure(fig, out_dir, stem, formats=formats)
        if data:
            arrays = {"alphas": grid.alphas, "gammas": grid.gammas, "values": grid.values}
            if grid.argmin_alpha is not None:
                arrays.update(argmin_alpha=grid.argmin_alpha, argmin_value=grid.argmin_value)
            written += write_data(out_dir, stem, **arrays)
            G, A = np.meshgrid(grid.gammas, grid.alphas, indexing="ij")
            table = np.column_stack([G.ravel(), A.ravel(), grid.values.ravel()])
            written += write_csv(out_dir, stem, table, header=("gamma", "alpha", "value"))
    return written
