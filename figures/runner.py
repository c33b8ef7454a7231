"""Generate every figure by name: the paper's heat maps and the exact-data figures.

:func:`run_figures` backs ``upg-theory figures --out DIR [--only NAMES] [--formats FMTS]
[--grid N] [--mdp FILE] [--seed S]``. It validates everything before it writes anything; bad
input raises :class:`upg_theory.errors.UserInputError` (a ``ValueError``) with a one-line message,
which the command line reports with exit code 2.

Files per figure ``NAME`` (all written to a temporary file and renamed):

* ``NAME.<fmt>`` for each requested format (e.g. ``png``, ``pdf``);
* ``NAME.npz`` with the plotted axis arrays and values (load with ``allow_pickle=False``);
* for the paper's heat maps also ``NAME.csv`` (long format: gamma, alpha, value);
* the ``.npz`` of an exact-data figure also holds ``mdp_source`` (the ``--mdp`` path, or
  ``default_mdp()``) and ``policy_source`` (how the policy was chosen).

``grid`` is the number of points per axis of the paper's heat maps (``fig1``, ``fig2``,
``fig6``, ``fig7``). The exact-data figures (``tightness``, ``bias``, ``mc_convergence``,
``mse_budget``) each need a few linear solves per point and keep their own small defaults
(documented in :mod:`figures.exact_figures`): a 25 x 25 (alpha, gamma) grid, up to 100
horizons, 20 000 sampled trajectories per estimator and 61 budgets. ``seed`` seeds the only
random figure, ``mc_convergence``. ``mdp_path`` replaces the built-in random MDP of the exact
figures; the policy is then :func:`figures.exact_figures.default_policy` of that MDP.

Rendering uses the Agg canvas only (no display, no pyplot state). Each figure's layout is computed
once, at the PNG resolution, and shared by all its formats (:mod:`figures.layout`).
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Iterable

from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from upg_theory.errors import UserInputError

__all__ = ["run_figures", "figure_names", "supported_formats", "MIN_GRID"]

#: How the exact figures choose their policy (:func:`figures.exact_figures.default_policy`).
DEFAULT_POLICY_TEXT = "fixed N(0, 1) logits, seed 7 (figures.exact_figures.default_policy)"
#: The smallest heat-map resolution that can be drawn (pcolormesh and contours need 2 x 2).
MIN_GRID = 2


def figure_names() -> list[str]:
    """All figure names, paper heat maps first: ``fig1, fig2, fig6, fig7, tightness, ...``."""
    from .exact_figures import EXACT_FIGURES
    from .heatmaps import PAPER_FIGURES

    return list(PAPER_FIGURES) + list(EXACT_FIGURES)


def supported_formats() -> list[str]:
    """File formats the Agg canvas can write (``png``, ``pdf``, ``svg``, ``eps``, ...)."""
    return sorted(FigureCanvasAgg(Figure()).get_supported_filetypes())


def _split(value, option: str) -> list[str]:
    """A comma-separated string or an iterable of strings -> stripped, de-duplicated list."""
    if isinstance(value, str):
        items = value.split(",")
    elif isinstance(value, Iterable):
        items = list(value)
    else:
        raise UserInputError(f"{option} must be a comma-separated list; got {value!r}")
    out: list[str] = []
    for item in items:
        if not isinstance(item, str):
            raise UserInputError(f"{option} entries must be strings; got {item!r}")
        item = item.strip()
        if not item:
            raise UserInputError(f"{option} has an empty entry in {value!r}")
        if item not in out:
            out.append(item)
    if not out:
        raise UserInputError(f"{option} names nothing")
    return out


def _check_names(only) -> list[str]:
    valid = figure_names()
    if only is None:
        return valid
    names = _split(only, "--only")
    for nm in names:
        if nm not in valid:
            raise UserInputError(f"unknown figure {nm!r} in --only; valid figures: {', '.join(valid)}")
    return names


def _check_formats(formats) -> list[str]:
    supported = supported_formats()
    fmts = [f.lower() for f in _split(formats, "--formats")]
    for f in fmts:
        if f not in supported:
            raise UserInputError(f"unknown format {f!r} in --formats; supported: {', '.join(supported)}")
    return list(dict.fromkeys(fmts))


def _check_int(value, option: str, minimum: int) -> int:
    if isinstance(value, bool) or not hasattr(value, "__index__"):
        raise UserInputError(f"{option} is {value!r}, expected an integer >= {minimum}")
    value = int(value.__index__())
    if value < minimum:
        raise UserInputError(f"{option} is {value}, expected an integer >= {minimum}")
    return value


def _load(mdp_path):
    from tabular_mdps import load_mdp

    try:
        return load_mdp(mdp_path)
    except OSError as exc:
        raise UserInputError(f"cannot read --mdp {str(mdp_path)!r}: {exc.strerror or exc}") from None


def _check_out(out) -> Path:
    from upg_theory.jsonio import ensure_writable_dir

    if out is None or (isinstance(out, str) and not out.strip()):
        raise UserInputError("--out must name an output folder")
    path = Path(out)
    if path.exists() and not path.is_dir():
        raise UserInputError(f"--out {str(path)!r} exists and is not a folder")
    return ensure_writable_dir(path)


def run_figures(out, only=None, formats="png,pdf", grid: int = 200, mdp_path=None,
                seed: int = 0, alpha_range=(0.0, 1.0), gamma_range=(0.9, 0.999),
                eh_convention: str = "lemma") -> list[Path]:
    """Build the requested figures and write them, with their data, to ``out``.

    Parameters
    ----------
    out : str or os.PathLike
        Output folder (created if missing).
    only : str or iterable of str, optional
        Figure names, comma-separated or as a list (default: all, see :func:`figure_names`).
    formats : str or iterable of str
        Image formats, default ``"png,pdf"`` (any of :func:`supported_formats`).
    grid : int
        Points per axis of the paper's heat maps (>= 2; default 200). The exact-data figures use
        their own small grids.
    mdp_path : str or os.PathLike, optional
        MDP file (.npz / .json) for the exact-data figures (default: the built-in random MDP).
    seed : int
        Seed of the Monte Carlo figure ``mc_convergence`` (>= 0; default 0).
    alpha_range, gamma_range : (low, high)
        Axes of the paper's heat maps: alpha in ``[low, high)`` (default [0, 1)), gamma in
        ``[low, high]`` (default [0.9, 0.999]).
    eh_convention : {"lemma", "corollary3", "sampled"}
        Which E[H] the sample-complexity maps (fig2, fig7) use: Lemma 2's (the paper's), the one
        stated in the proof of Corollary 3, or the true expected number of state-action pairs the
        algorithm visits. With a non-default convention the files are named ``fig2_<convention>``.

    Returns
    -------
    list of pathlib.Path
        Exactly the files written, in the order written.

    Raises
    ------
    UserInputError
        Unknown figure name or format, ``grid < 2``, negative seed, unreadable MDP file, or an
        output folder that cannot be created or written — all detected before any file is
        written.
    """
    names = _check_names(only)
    fmts = _check_formats(formats)
    grid = _check_int(grid, "--grid", MIN_GRID)
    seed = _check_int(seed, "--seed", 0)
    from .heatmaps import axis_grid

    try:
        axis_grid(2, *alpha_range, include_high=False, name="--alpha-range")
        axis_grid(2, *gamma_range, include_high=True, name="--gamma-range")
    except (TypeError, ValueError) as exc:
        raise UserInputError(str(exc)) from None
    if eh_convention not in ("lemma", "corollary3", "sampled"):
        raise UserInputError(f"--eh-convention is {eh_convention!r}, expected lemma, corollary3 or sampled")

    from .exact_figures import EXACT_FIGURES, default_mdp, default_policy
    from .heatmaps import PAPER_FIGURES, generate_paper_figures
    from .output import write_data, write_figure

    exact = [nm for nm in names if nm in EXACT_FIGURES]
    mdp = _load(os.fspath(mdp_path)) if mdp_path is not None else None
    if exact and mdp is None:
        mdp = default_mdp()
    policy = default_policy(mdp) if mdp is not None else None
    out_dir = _check_out(out)
    # recorded in each exact figure's .npz, so a report can say what the figure was drawn from
    provenance = {"mdp_source": os.fspath(mdp_path) if mdp_path is not None else "default_mdp()",
                  "policy_source": DEFAULT_POLICY_TEXT}

    written: list[Path] = []
    for nm in names:
        if nm in PAPER_FIGURES:
            written += generate_paper_figures(out_dir, names=[nm], formats=fmts, n_alpha=grid,
                                              n_gamma=grid, alpha_range=alpha_range,
                                              gamma_range=gamma_range, eh_convention=eh_convention)
            continue
        spec = EXACT_FIGURES[nm]
        data, fig = spec.build(mdp=mdp, policy=policy, rng=seed)
        written += write_figure(fig, out_dir, nm, formats=fmts)
        written += write_data(out_dir, nm, **data.arrays(), **provenance)
    return written
