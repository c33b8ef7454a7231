"""Tick labels of logarithmic axes in plain text (Unicode superscripts) instead of mathtext.

Matplotlib labels log axes and log colour bars with mathtext strings such as
``$\\mathdefault{10^{-4}}$``; every distinct string is parsed by its TeX-subset parser once per
resolution and font size, which made up a third of the time to draw the paper's heatmaps. The
same labels in plain text (``10⁻⁴``, ``2×10³``) need no parsing. Which ticks get a label is left to
matplotlib's own formatter: :class:`PlainLogFormatter` only rewrites the strings it returns.
"""

from __future__ import annotations

import re

from matplotlib import ticker

__all__ = ["InViewLocator", "PlainLogFormatter", "plain_text", "plain_log_tick_labels", "superscript"]

_SUPERSCRIPT = str.maketrans("0123456789-", "⁰¹²³⁴⁵⁶⁷⁸⁹⁻")
_SCI = re.compile(r"^\$\\mathdefault\{(?:(?P<coef>[0-9.]+)\\times)?(?P<base>\d+)\^\{(?P<exp>-?\d+)\}\}\$$")
_PLAIN = re.compile(r"^\$\\mathdefault\{(?P<text>[0-9.\-−]*)\}\$$")


def superscript(n: int) -> str:
    """The integer ``n`` in Unicode superscript digits (``-4`` -> ``⁻⁴``)."""
    return str(int(n)).translate(_SUPERSCRIPT)


def plain_text(label: str) -> str:
    """``$\\mathdefault{2\\times10^{-4}}$`` -> ``2×10⁻⁴``; other strings are returned unchanged."""
    m = _SCI.match(label)
    if m:
        coef = f"{m['coef']}×" if m["coef"] else ""
        return f"{coef}{m['base']}{superscript(m['exp'])}"
    m = _PLAIN.match(label)
    return m["text"].replace("-", "−") if m else label


class PlainLogFormatter(ticker.Formatter):
    """Wraps an axis's formatter and returns its labels as :func:`plain_text`."""

    def __init__(self, inner: ticker.Formatter):
        self.inner = inner

    def set_axis(self, axis):
        super().set_axis(axis)
        self.inner.set_axis(axis)

    def set_locs(self, locs):
        self.inner.set_locs(locs)

    def __call__(self, x, pos=None):
        return plain_text(self.inner(x, pos))

    def format_data(self, value):
        return self.inner.format_data(value)

    def format_data_short(self, value):
        return self.inner.format_data_short(value)

    def get_offset(self):
        return self.inner.get_offset()


#: Slack (decades) beyond the view interval within which a log tick is still kept; matplotlib
#: draws a tick only within ~1e-10 of the interval's width of it, so none that is drawn is dropped.
_IN_VIEW_SLACK_DECADES = 1e-6


class InViewLocator(ticker.Locator):
    """Wraps a log axis's locator and returns only the ticks inside the view interval.

    :class:`matplotlib.ticker.LogLocator` also returns the ticks of the decades around the view,
    which are never drawn; matplotlib still creates a tick (two lines, two texts) for each and
    formats its label at every measurement. The log formatters do not look at the locations, so
    the drawn ticks and labels are exactly the same.
    """

    def __init__(self, inner: ticker.Locator):
        self.inner = inner

    def set_axis(self, axis):
        super().set_axis(axis)
        self.inner.set_axis(axis)

    def __call__(self):
        lo, hi = sorted(self.axis.get_view_interval())
        return self._in_view(self.inner(), lo, hi)

    def tick_values(self, vmin, vmax):
        return self.inner.tick_values(vmin, vmax)

    def nonsingular(self, v0, v1):
        return self.inner.nonsingular(v0, v1)

    def view_limits(self, vmin, vmax):
        return self.inner.view_limits(vmin, vmax)

    @staticmethod
    def _in_view(locs, lo, hi):
        import numpy as np

        locs = np.asarray(locs, dtype=float)
        if not (lo > 0 and np.isfinite(hi)) or locs.size == 0:
            return locs
        with np.errstate(divide="ignore", invalid="ignore"):
            dec = np.log10(locs)
        keep = (dec >= np.log10(lo) - _IN_VIEW_SLACK_DECADES) & (dec <= np.log10(hi) + _IN_VIEW_SLACK_DECADES)
        return locs[keep]


def plain_log_tick_labels(fig) -> None:
    """Give every logarithmic axis of ``fig`` (colour bars included) plain-text tick labels, and
    let it make tick objects only for the ticks it draws (:class:`InViewLocator`)."""
    for ax in fig.axes:
        for axis in (ax.xaxis, ax.yaxis):
            if axis.get_scale() != "log":
                continue
            for getter, setter in ((axis.get_major_formatter, axis.set_major_formatter),
                                   (axis.get_minor_formatter, axis.set_minor_formatter)):
                fmt = getter()
                if not isinstance(fmt, PlainLogFormatter):
                    setter(PlainLogFormatter(fmt))
            for getter, setter in ((axis.get_major_locator, axis.set_major_locator),
                                   (axis.get_minor_locator, axis.set_minor_locator)):
                loc = getter()
                if not isinstance(loc, InViewLocator):
                    setter(InViewLocator(loc))
