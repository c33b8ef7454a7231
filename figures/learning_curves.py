"""Learning curves of exact J, drawn like Figs. 3-5 and 8-12 of the paper.

One panel per instance (MDP at one γ); per estimator the mean over runs and a shaded 95 %
confidence band, against the iteration or against the number of sampled transitions
(environment interactions). The experiments pass normalised J, (J - J0)/(J* - J0), the
quantity their tests use, with bands clipped to the attainable range
(:func:`upg_theory.experiments.curves.normalised_curves`); a per-transition panel marks the
budget B of its test (a vertical dashed line) and every panel may carry a note under its
x label (the transitions per iteration of each estimator). The data come from
:mod:`upg_theory.experiments` (this module only draws); no pyplot state is used (Agg canvas).
"""

from __future__ import annotations

import math

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.ticker import EngFormatter, MaxNLocator

from .ticks import plain_log_tick_labels

__all__ = ["learning_curves_figure", "COLORS", "BUDGET_LABEL", "BUDGET_STYLE"]

#: A fixed colour per estimator label (the same in every figure).
COLORS = {
    "gpomdp_H": "#d62728", "gpomdp_2H": "#ff7f0e", "ugpomdp": "#1f77b4",
    "alpha_ugpomdp_0.25": "#17becf", "alpha_ugpomdp_0.5": "#2ca02c",
    "alpha_ugpomdp_0.75": "#9467bd", "qpgt": "#8c564b", "rpg": "#e377c2",
}

#: Legend text and line style of the budget line of a per-transition panel.
BUDGET_LABEL = "budget B of the test"
BUDGET_STYLE = {"color": "0.15", "ls": "--", "lw": 1.0}


def _panel(ax, panel, labels, display, xlabel, ylabel) -> None:
    """Draw one panel (curves, bands, J* line, budget line, labels and note)."""
    x = np.asarray(panel["x"], dtype=float)
    for lab in labels:
        c = panel["curves"].get(lab)
        if c is None:
            continue
        color = COLORS.get(lab)
        ax.plot(x, c["mean"], color=color, lw=1.4, label=display.get(lab, lab))
        ax.fill_between(x, c["low"], c["high"], color=color, alpha=0.2, lw=0)
    if panel.get("J_star") is not None:
        ax.axhline(panel["J_star"], color="0.4", ls=":", lw=1.0, label="J*")
    if panel.get("budget") is not None:
        ax.axvline(panel["budget"], label=BUDGET_LABEL, **BUDGET_STYLE)
    ax.set_title(panel.get("title", ""), fontsize=10)
    note = panel.get("note")
    ax.set_xlabel(xlabel + (f"\n{note}" if note else ""), fontsize=8)
    ax.set_ylabel(ylabel, fontsize=9)
    ax.tick_params(labelsize=8)
    ax.xaxis.set_major_locator(MaxNLocator(nbins=6, integer=True))  # counts: whole numbers
    if panel.get("budget") is not None or np.nanmax(x, initial=0.0) >= 10_000:
        ax.xaxis.set_major_formatter(EngFormatter(sep=""))  # 120k, 1.2M: short tick labels
    ax.grid(alpha=0.3)


def _legend_entries(axes):
    """Handles and names of every label drawn in any panel, first occurrence first."""
    seen = {}
    for ax in axes:
        for h, n in zip(*ax.get_legend_handles_labels()):
            seen.setdefault(n, h)
    return list(seen.values()), list(seen)


def learning_curves_figure(panels, labels, display=None, xlabel="iteration",
                           ylabel="exact J(θ_k)", title=None, ncols=None) -> Figure:
    """A figure of learning curves.

    Parameters
    ----------
    panels : list of dict
        Each with ``"title"``, ``"x"`` (G,), ``"curves"``: ``{label: {"mean", "low", "high"}}``
        (arrays (G,); NaN points are not drawn) and optionally ``"J_star"`` (a dotted line),
        ``"budget"`` (a dashed vertical line: the budget of the panel's test) and ``"note"``
        (a line of text under the x label).
    labels : sequence of str
        Which curves to draw, in legend order.
    display : dict, optional
        Legend text per label.
    xlabel, ylabel, title : str
    ncols : int, optional

    Returns
    -------
    matplotlib.figure.Figure
    """
    display = display or {}
    n = max(1, len(panels))
    ncols = ncols or min(n, 3)
    nrows = math.ceil(n / ncols)
    fig = Figure(figsize=(4.2 * ncols, 3.2 * nrows + 0.8), layout="constrained")
    FigureCanvasAgg(fig)
    axes = fig.subplots(nrows, ncols, squeeze=False)
    for ax, panel in zip(axes.ravel(), panels):
        _panel(ax, panel, labels, display, xlabel, ylabel)
    for ax in axes.ravel()[len(panels):]:
        ax.set_visible(False)
    handles, names = _legend_entries(axes.ravel()[:len(panels)])
    if handles:
        fig.legend(handles, names, loc="outside lower center", ncols=min(len(names), 4), fontsize=8)
    if title:
        fig.suptitle(title, fontsize=10)
    plain_log_tick_labels(fig)
    return fig
