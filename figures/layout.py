"""Fix a figure's layout once, so that every file format is drawn without re-running it.

A figure built with ``layout="constrained"`` re-runs the constrained-layout solver on every draw,
and every draw also re-places the axis labels below/beside the tick labels, the titles above the
axes and each ``loc="best"`` legend, each by measuring tick labels again (the tick labels of a log
axis are regenerated for every measurement). ``savefig`` of a figure with a layout engine moreover
makes a complete measuring draw before the real one. Saving a figure as PNG and PDF therefore ran
the layout solver twice and every placement four times, which made up about half the CPU time of
``upg-theory figures``.

:func:`freeze_layout` runs the figure's layout engine once, on the Agg renderer at the resolution
of the PNG output, measures where matplotlib's automatic placement puts the axis labels, titles
and best legends on that layout, and then pins exactly those positions in resolution-independent
coordinates (figure / axes fractions):

* the layout engine is removed (axes keep the positions the engine computed), which also spares
  the measuring draw ``savefig`` makes before the real one whenever a figure has an engine;
* each axis label gets :meth:`matplotlib.axis.Axis.set_label_coords` at its measured position;
* each title keeps its measured height (automatic re-positioning is switched off);
* each ``loc="best"`` legend gets the measured lower-left corner as a coordinate ``loc``.

Text scales with the resolution like the figure does, so the pinned positions are those the
automatic placement finds at any resolution up to a fraction of a pixel (hinting). What is drawn is
unchanged: the same artists, texts, ticks and colours, at the positions of the first layout. The
PNG is pixel for pixel the one the constrained layout draws (tested); the PDF now shows the PNG's
layout, where before it had its own, measured with 72-dpi text metrics (axes up to ~2 pt apart).
"""

from __future__ import annotations

from contextlib import contextmanager

__all__ = ["SAVE_DPI", "at_dpi", "freeze_layout", "is_frozen"]

#: Resolution (dots per inch) of the raster files; the layout is measured at this resolution.
SAVE_DPI = 150

# attribute set on a figure once its layout has been fixed (so a second write reuses it)
_FROZEN = "_upg_layout_frozen"


@contextmanager
def at_dpi(fig, dpi):
    """Temporarily set the resolution of ``fig`` to ``dpi`` (as ``savefig(dpi=...)`` does while it
    prints), so that measurements are made on the Agg renderer the raster file is drawn with."""
    old = fig.dpi
    if dpi is not None and dpi != old:
        fig.set_dpi(dpi)
    try:
        yield
    finally:
        if fig.dpi != old:
            fig.set_dpi(old)


def _remove_layout_engine(fig) -> None:
    """No layout engine at all, so ``savefig`` draws once per format.

    ``set_layout_engine("none")`` would leave a place-holder engine, and with any engine set
    ``savefig`` first runs a complete measuring draw before the real one.
    """
    import matplotlib as mpl

    with mpl.rc_context({"figure.autolayout": False, "figure.constrained_layout.use": False}):
        fig.set_layout_engine(None)


def _pin_axis_labels(ax) -> None:
    """Pin the x and y labels of ``ax`` where the automatic placement put them (axes fractions)."""
    to_axes = ax.transAxes.inverted()
    for axis in (ax.xaxis, ax.yaxis):
        label = axis.label  # empty labels too: placing them also measures the tick labels
        pixels = label.get_transform().transform(label.get_position())
        x, y = to_axes.transform(pixels)
        axis.set_label_coords(float(x), float(y))


def _pin_titles(ax) -> None:
    """Keep the titles of ``ax`` at their measured height (no re-positioning on later draws)."""
    if hasattr(ax, "_autotitlepos"):
        ax._autotitlepos = False


def _pin_best_legend(legend, renderer) -> None:
    """Replace ``loc="best"`` by the lower-left corner it chose, as a fraction of its anchor box."""
    if legend is None or getattr(legend, "_loc", None) != 0 or not hasattr(legend, "set_loc"):
        return
    box = legend.get_window_extent(renderer)
    anchor = legend.get_bbox_to_anchor()
    if anchor.width <= 0 or anchor.height <= 0:
        return
    legend.set_loc(((box.x0 - anchor.x0) / anchor.width, (box.y0 - anchor.y0) / anchor.height))


def is_frozen(fig) -> bool:
    """Whether :func:`freeze_layout` has fixed the layout of ``fig``."""
    return bool(getattr(fig, _FROZEN, False))


def freeze_layout(fig, dpi: float | None = None) -> bool:
    """Run the layout of ``fig`` once at ``dpi`` and pin every automatically placed element.

    Parameters
    ----------
    fig : matplotlib.figure.Figure
        A figure on an Agg canvas (``FigureCanvasAgg``); anything else is left unchanged.
    dpi : float, optional
        Resolution of the measuring draw (default the figure's own); pass the PNG resolution so
        that the PNG is drawn on the same renderer and reuses its text measurements.

    Returns
    -------
    bool
        True if the layout of ``fig`` is fixed (now or by an earlier call), False if ``fig``
        cannot be measured (no Agg renderer) and was left as it was.
    """
    if is_frozen(fig):
        return True
    canvas = getattr(fig, "canvas", None)
    if canvas is None or not hasattr(canvas, "get_renderer") or not hasattr(fig, "get_layout_engine"):
        return False
    with at_dpi(fig, dpi):
        renderer = canvas.get_renderer()
        engine = fig.get_layout_engine()
        if engine is not None:
            engine.execute(fig)
        _remove_layout_engine(fig)
        for ax in fig.axes:
            if not ax.get_visible():
                continue
            # places titles, axis labels and offset texts on the final layout, as a draw does
            ax.get_tightbbox(renderer)
            _pin_titles(ax)
            _pin_axis_labels(ax)
            _pin_best_legend(ax.get_legend(), renderer)
    setattr(fig, _FROZEN, True)
    return True
