"""Time to build the four paper heat maps (Figs. 1, 2, 6, 7) and to render and save them.

Prints, for an n x n grid (default 400 x 400):

* seconds to compute the values of all four grids (``heatmap_values``), and the full grids
  including the refined argmin-alpha curves of Figs. 2 and 7 (``heatmap_grid``);
* seconds to render and save all four figures as PNG and PDF;
* a naive baseline -- a Python double loop over cells calling the printed eqs. (30)/(31) with
  ``math``-module floats -- timed on a smaller grid and scaled to n x n, and its ratio to the
  vectorised values;
* CPU seconds (user + system of this process, medians of ``--repeat`` interleaved runs) to draw
  and save all eight figures of ``upg-theory figures`` (grid ``--figure-grid``, default 200, as
  the command) with the layout fixed once (:func:`figures.layout.freeze_layout`, what
  ``write_figure`` does) against the same figures kept on matplotlib's constrained layout, which
  re-runs the layout and a measuring draw for every format -- for PNG + PDF (the command's
  default) and for PNG alone (what ``upg-theory verify`` draws) -- and the ratios;
* CPU seconds of the whole ``upg-theory figures`` command in a child process, against its target.

Run ``python benchmarks/bench_figures.py [--n 400] [--baseline-n 100] [--repeat 3] [--figure-grid 200]``.
"""

from __future__ import annotations

import argparse
import math
import statistics
import tempfile
import time
from pathlib import Path
from unittest import mock

from figures import exact_figures, heatmaps
from figures.output import write_figure


def _best_of(repeat, fn):
    best, result = math.inf, None
    for _ in range(repeat):
        t0 = time.perf_counter()
        result = fn()
        best = min(best, time.perf_counter() - t0)
    return best, result


def _naive_cell(kind, g, a):
    """One cell from the printed formulas with math floats (alpha = 0 via the limit x -> 1)."""
    x = g**a
    if x == 1.0:
        f1 = 3.0 / (1 - g) ** 3 - 2.0 / (1 - g) ** 2
        f2 = 2.0 / (1 - g) ** 2 - 1.0 / (1 - g)
    else:
        f1 = (((1 - x) ** 2 - (1 - x) * (x - g) - (x - g) ** 2) / ((1 - g) ** 2 * (1 - x) ** 3)
              + x * (x - g) * ((1 - x) + (1 - g * x)) / ((1 - x) ** 3 * (1 - g * x) ** 2))
        f2 = ((1 - g) - 2 * (x - g)) / ((1 - g) * (1 - x) ** 2) + x * (x - g) / ((1 - x) ** 2 * (1 - g * x))
    eh = 1.0 / (1.0 - g ** (1.0 - a))
    if kind == "fig1":
        return f1
    if kind == "fig2":
        return f1 * eh
    if kind == "fig6":
        return f2 / (1 - g) ** 2
    return f2 / (1 - g) ** 2 * eh


def _naive_grids(alphas, gammas):
    out = {}
    for kind in heatmaps.KINDS:
        rows = []
        for g in gammas:
            rows.append([_naive_cell(kind, float(g), float(a)) for a in alphas])
        out[kind] = rows
    return out


def _figure_data(grid_n):
    """The data of the eight figures of ``upg-theory figures`` (computed once, not timed)."""
    alphas, gammas = heatmaps.default_alphas(grid_n), heatmaps.default_gammas(grid_n)
    grids = {nm: heatmaps.PAPER_FIGURES[nm].grid(alphas=alphas, gammas=gammas) for nm in heatmaps.PAPER_FIGURES}
    mdp = exact_figures.default_mdp()
    policy = exact_figures.default_policy(mdp)
    data = {}
    for nm, spec in exact_figures.EXACT_FIGURES.items():
        options = {"rng": 0} if spec.random else {}
        data[nm] = (spec.figure, spec.data(mdp=mdp, policy=policy, **options))
    return grids, data


def _constrained_contours(fig):
    """The heat maps' layout step as it was: run the engine, keep it (so every save re-runs it)."""
    fig.get_layout_engine().execute(fig)
    return True


def _render_all(grids, data, formats, out: Path, frozen: bool) -> float:
    """CPU seconds to build and save every figure in ``formats``; ``frozen=False`` keeps the
    constrained layout (the heat maps' contour step included) and saves with ``fig.savefig``."""
    t0 = time.process_time()
    patch = (mock.patch.object(heatmaps, "freeze_layout", _constrained_contours) if not frozen
             else mock.patch.object(heatmaps, "freeze_layout", heatmaps.freeze_layout))
    with patch:
        figs = [(nm, heatmaps.heatmap_figure(gr)) for nm, gr in grids.items()]
    figs += [(nm, build(d)) for nm, (build, d) in data.items()]
    for nm, fig in figs:
        if frozen:
            write_figure(fig, out, nm, formats=formats)
        else:
            for fmt in formats:
                fig.savefig(out / f"{nm}.{fmt}", format=fmt, dpi=150)
    return time.process_time() - t0


def _layout_comparison(grid_n, repeat):
    grids, data = _figure_data(grid_n)
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp)
        _render_all(grids, data, ("png",), out, frozen=True)  # warm the font and glyph caches
        for formats in (("png", "pdf"), ("png",)):
            fixed, constrained = [], []
            for _ in range(repeat):  # interleaved, so machine load affects both alike
                constrained.append(_render_all(grids, data, formats, out, frozen=False))
                fixed.append(_render_all(grids, data, formats, out, frozen=True))
            rows.append((formats, statistics.median(fixed), statistics.median(constrained)))
    return rows


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--n", type=int, default=400, help="grid points per axis (default 400)")
    parser.add_argument("--baseline-n", type=int, default=100, help="grid points per axis of the naive loop")
    parser.add_argument("--repeat", type=int, default=3, help="repetitions; the best time is reported")
    parser.add_argument("--figure-grid", type=int, default=200,
                        help="heat-map grid of the render comparison (default 200, as upg-theory figures)")
    args = parser.parse_args(argv)

    # one BLAS thread, as the command line runs
    import scipy.linalg  # noqa: F401
    from threadpoolctl import threadpool_limits

    threadpool_limits(limits=1)

    alphas, gammas = heatmaps.default_alphas(args.n), heatmaps.default_gammas(args.n)
    t_values, _ = _best_of(args.repeat, lambda: [heatmaps.heatmap_values(k, alphas, gammas)
                                                  for k in heatmaps.KINDS])
    t_grids, grids = _best_of(args.repeat, lambda: [heatmaps.heatmap_grid(k, alphas=alphas, gammas=gammas)
                                                     for k in heatmaps.KINDS])
    with tempfile.TemporaryDirectory() as tmp:
        t_render, _ = _best_of(1, lambda: [write_figure(heatmaps.heatmap_figure(gr), tmp, gr.kind)
                                           for gr in grids])

    nb = args.baseline_n
    b_alphas, b_gammas = heatmaps.default_alphas(nb), heatmaps.default_gammas(nb)
    t_naive_small, _ = _best_of(args.repeat, lambda: _naive_grids(b_alphas, b_gammas))
    t_naive = t_naive_small * (args.n * args.n) / (nb * nb)

    cells = 4 * args.n * args.n
    print(f"grid {args.n} x {args.n}, 4 figures ({cells} cells)")
    print(f"  values (heatmap_values), all four:         {t_values:9.4f} s  ({cells / t_values:,.0f} cells/s)")
    print(f"  grids incl. argmin curves (heatmap_grid):  {t_grids:9.4f} s")
    print(f"  render + save PNG and PDF, all four:       {t_render:9.4f} s")
    print(f"naive baseline (Python loop, printed formula, math floats) on {nb} x {nb}, scaled to {args.n} x {args.n}:")
    print(f"  values, all four:                          {t_naive:9.4f} s  (measured {t_naive_small:.4f} s)")
    print(f"  speed-up of heatmap_values over baseline:  {t_naive / t_values:9.1f} x")
    print(f"  speed-up of heatmap_grid over baseline:    {t_naive / t_grids:9.1f} x  (grid also refines the argmin)")

    rows = _layout_comparison(args.figure_grid, args.repeat)
    print(f"draw + save all 8 figures of `upg-theory figures` (grid {args.figure_grid}), CPU seconds, "
          f"median of {args.repeat}:")
    for formats, fixed, constrained in rows:
        what = "+".join(formats)
        print(f"  {what:8s} layout fixed once: {fixed:7.2f} s   constrained layout per format: "
              f"{constrained:7.2f} s   ratio {fixed / constrained:5.2f}")
    cpu = _command_cpu()
    print(f"`upg-theory figures` (all eight, PNG and PDF, start-up included): {cpu:.1f} CPU s "
          f"(target <= {TARGET_COMMAND_CPU:g}: {'met' if cpu <= TARGET_COMMAND_CPU else 'NOT met'})")


#: Target of issue 13 for the whole ``upg-theory figures`` command on a 2-core machine, CPU seconds.
TARGET_COMMAND_CPU = 12.0


def _command_cpu() -> float:
    """CPU seconds (user + system) of ``upg-theory figures --out TMP`` in a child process."""
    import resource
    import subprocess
    import sys

    def children():
        ru = resource.getrusage(resource.RUSAGE_CHILDREN)
        return ru.ru_utime + ru.ru_stime

    with tempfile.TemporaryDirectory() as tmp:
        before = children()
        subprocess.run([sys.executable, "-m", "upg_theory.cli", "figures", "--out", f"{tmp}/figs"],
                       check=True, capture_output=True)
        return children() - before


if __name__ == "__main__":
    main()
