r"""Figures drawn from exact data: what the estimators really do on a finite MDP.

Four figures complement the paper's heat maps of the bounds (Figs. 1, 2, 6, 7). Each one is a
*data function* (exact linear-algebra quantities, plus one seeded Monte Carlo run for
``mc_convergence``) returning a small frozen dataclass of arrays with a ``title`` naming the
equation or lemma it shows, and a *figure builder* turning that dataclass into a
:class:`matplotlib.figure.Figure` (drawn on an Agg canvas, never on a display).

``tightness``
    :math:`\mathbb{E}\|g\|^2/\nu` over an :math:`(\alpha, \gamma)` grid for α-UGPOMDP, with
    :math:`\nu = G^2 r_{\max}^2 f_1(\gamma^\alpha)` (eqs. 29-30), and for α-QPGT, with
    :math:`\nu = G^2 r_{\max}^2 f_2(\gamma^\alpha)/(1-\gamma)^2` (eqs. 29, 31); Theorem 8.
``bias``
    The truncation bias :math:`\|\mathbb{E}[g_{\mathrm{GPOMDP}}(H)] - \nabla J\|` of eq. (7) against
    :math:`H`, beside :math:`\gamma^H` scaled to agree at :math:`H = 1`, and the bias of UGPOMDP
    (eq. 11), which is zero (Lemma 1) up to rounding.
``mc_convergence``
    The running-mean error :math:`\|\bar g_n - \nabla J\|` of one seeded run of each estimator
    against :math:`n`, beside the exact root-mean-square error
    :math:`\sqrt{\|b\|^2 + \mathrm{Var}/n}` (:math:`= \sqrt{\mathrm{Var}/n}` when unbiased) and the
    shaded band :math:`\|b\| \pm \sqrt{\mathrm{Var}/n}` (from 0 when unbiased), with
    :math:`\mathrm{Var} = \mathbb{E}\|g\|^2 - \|\mathbb{E} g\|^2` from the exact moments.
``mse_budget``
    The mean squared error of the gradient averaged over a budget of :math:`B` transitions,
    :math:`\|b\|^2 + \mathrm{Var}\,\mathbb{E}[\text{length}]/B` (the batch form of eq. (32) with
    :math:`m = B/\mathbb{E}[\text{length}]` trajectories), for GPOMDP(H) at several H, UGPOMDP,
    α-UGPOMDP, Q-PGT and RPG; with the H that minimises GPOMDP's error at each budget. Drawn as
    small multiples of at most six series: GPOMDP(H) against UGPOMDP, the unbiased estimators'
    constant :math:`B\cdot\mathrm{MSE}`, and the optimal H.

Each figure has its own small default grid (``tightness``: 25 x 25 cells; ``bias``: up to 100
horizons; ``mc_convergence``: 20 000 trajectories per estimator; ``mse_budget``: 61 budgets); the
heat-map resolution ``--grid`` of the command line does not apply to them.

When no MDP is given the figures use :func:`default_mdp` (a seeded random MDP, S = 4, A = 2,
gamma = 0.9); when no policy is given, :func:`default_policy` (fixed seeded Gaussian logits).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Callable

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.colors import LogNorm
from matplotlib.figure import Figure

from tabular_mdps import FiniteMDP, SoftmaxPolicy, els_constants, policy_gradient, random_mdp
from tabular_mdps import random_policy_logits

from .ticks import plain_log_tick_labels

__all__ = [
    "DEFAULT_MDP_SEED",
    "DEFAULT_POLICY_SEED",
    "MC_BACKEND",
    "EXACT_FIGURES",
    "ExactFigure",
    "FigureData",
    "TightnessData",
    "BiasData",
    "MCConvergenceData",
    "MSEBudgetData",
    "default_mdp",
    "default_policy",
    "tightness_data",
    "tightness_figure",
    "bias_data",
    "bias_figure",
    "mc_convergence_data",
    "mc_convergence_figure",
    "mse_budget_data",
    "mse_budget_figure",
]

#: Seed of the built-in random MDP used when no MDP is given.
DEFAULT_MDP_SEED = 20240607
#: Seed of the fixed policy logits used when no policy is given.
DEFAULT_POLICY_SEED = 7

_EPS = np.finfo(np.float64).eps


# ----------------------------------------------------------------------------- defaults
def default_mdp() -> FiniteMDP:
    """The built-in MDP of the exact figures: ``random_mdp(4, 2, gamma=0.9)`` with a fixed seed.

    Returns
    -------
    FiniteMDP
        Dense Dirichlet kernel, rewards uniform on [-1, 1), seed :data:`DEFAULT_MDP_SEED`.
    """
    return random_mdp(4, 2, gamma=0.9, rng=DEFAULT_MDP_SEED)


def default_policy(mdp: FiniteMDP) -> SoftmaxPolicy:
    """A fixed, non-uniform tabular softmax policy for ``mdp``: N(0, 1) logits, seed 7.

    Parameters
    ----------
    mdp : FiniteMDP
        Only its numbers of states and actions are used.

    Returns
    -------
    SoftmaxPolicy
    """
    return SoftmaxPolicy(random_policy_logits(mdp.n_states, mdp.n_actions, scale=1.0,
                                              rng=DEFAULT_POLICY_SEED))


def _resolve(mdp, policy):
    mdp = default_mdp() if mdp is None else mdp
    if not isinstance(mdp, FiniteMDP):
        raise ValueError(f"mdp must be a FiniteMDP, got {type(mdp).__name__}")
    policy = default_policy(mdp) if policy is None else policy
    return mdp, policy


def _estimators():
    from upg_theory import estimators

    return estimators


def _gpomdp_table(mdp: FiniteMDP, policy, horizons: np.ndarray, grad: np.ndarray):
    """Exact bias norms and variances of GPOMDP (eq. 7) at every H in ``horizons``.

    One backward recursion up to ``max(horizons)`` gives the moments at all horizons
    (:func:`upg_theory.exact_moments.gpomdp_moments_by_horizon`).
    """
    from upg_theory.exact_moments import gpomdp_moments_by_horizon

    means, second = gpomdp_moments_by_horizon(mdp, policy, int(horizons.max()))
    means = np.asarray(means, dtype=np.float64)[horizons]
    second = np.asarray(second, dtype=np.float64)[horizons]
    bias = np.linalg.norm(means - grad, axis=1)
    variance = second - np.einsum("hd,hd->h", means, means)
    return bias, variance


# ----------------------------------------------------------------------------- data containers
@dataclass(frozen=True)
class FigureData:
    """Base of the figure data classes: ``arrays()`` gives every field as a NumPy array."""

    def arrays(self) -> dict[str, np.ndarray]:
        """All fields as NumPy arrays (strings become 0-d or 1-d unicode arrays), for ``.npz``."""
        return {f.name: np.asarray(getattr(self, f.name)) for f in dataclasses.fields(self)}


@dataclass(frozen=True)
class TightnessData(FigureData):
    r"""Exact second moments and their bounds over an :math:`(\alpha, \gamma)` grid (Theorem 8).

    Arrays indexed ``[i_gamma, i_alpha]``.

    Attributes
    ----------
    title : str
    alpha : (n_alpha,) ndarray
    gamma : (n_gamma,) ndarray
    second_moment_ugpomdp, nu_ugpomdp, ratio_ugpomdp : (n_gamma, n_alpha) ndarray
        Exact :math:`\mathbb{E}\|g\|^2` of α-UGPOMDP (eq. 12), :math:`G^2r_{\max}^2f_1(\gamma^\alpha)`
        and their ratio.
    second_moment_qpgt, nu_qpgt, ratio_qpgt : (n_gamma, n_alpha) ndarray
        The same for α-QPGT (eq. 13) with :math:`G^2r_{\max}^2f_2(\gamma^\alpha)/(1-\gamma)^2`.
    G2, r_max : float
        :math:`G^2` of Assumption 5 at the policy (``els_constants``) and :math:`\max|r|`.
    """

    title: str
    alpha: np.ndarray
    gamma: np.ndarray
    second_moment_ugpomdp: np.ndarray
    nu_ugpomdp: np.ndarray
    ratio_ugpomdp: np.ndarray
    second_moment_qpgt: np.ndarray
    nu_qpgt: np.ndarray
    ratio_qpgt: np.ndarray
    G2: float
    r_max: float


@dataclass(frozen=True)
class BiasData(FigureData):
    r"""Truncation bias of GPOMDP against H, the :math:`\gamma^H` reference and UGPOMDP's bias.

    Attributes
    ----------
    title : str
    horizon : (n,) int ndarray
        Horizons H (increasing, starting at 1).
    bias_gpomdp : (n,) ndarray
        :math:`\|\mathbb{E}[g_{\mathrm{GPOMDP}}(H)] - \nabla J\|` (eq. 7), exact.
    reference : (n,) ndarray
        :math:`\gamma^{H}\,\|b(1)\|/\gamma`, the geometric rate through the value at ``H = 1``.
    bias_ugpomdp : float
        :math:`\|\mathbb{E}[g_{\mathrm{UGPOMDP}}] - \nabla J\|`, zero by Lemma 1 (rounding only).
    rounding_level : float
        :math:`\epsilon_{\mathrm{mach}}\|\nabla J\|`, where UGPOMDP's bias is drawn if it is smaller.
    grad_norm : float
        :math:`\|\nabla J\|`.
    gamma : float
    """

    title: str
    horizon: np.ndarray
    bias_gpomdp: np.ndarray
    reference: np.ndarray
    bias_ugpomdp: float
    rounding_level: float
    grad_norm: float
    gamma: float


@dataclass(frozen=True)
class MCConvergenceData(FigureData):
    r"""Running-mean errors of seeded samples and their exact root-mean-square values.

    Attributes
    ----------
    title : str
    labels : (k,) str ndarray
        One label per estimator.
    names : (k,) str ndarray
        Registry names of the estimators.
    n : (p,) int ndarray
        Numbers of trajectories at which the running mean is recorded.
    error : (k, p) ndarray
        :math:`\|\bar g_n - \nabla J\|` of the running mean of the first ``n`` samples.
    band : (k, p) ndarray
        Exact :math:`\sqrt{\mathbb{E}\|\bar g_n - \nabla J\|^2} = \sqrt{\|b\|^2 + \mathrm{Var}/n}`
        (the RMS-error curve); equal to :math:`\sqrt{\mathrm{Var}/n}` for the unbiased estimators.
    band_low, band_high : (k, p) ndarray
        The shaded band :math:`\|b\| \pm \sqrt{\mathrm{Var}/n}` (lower edge clipped at 0): by
        the triangle inequality the error lies in it whenever :math:`\|\bar g_n - \mathbb{E}g\|`
        is at most its RMS value :math:`\sqrt{\mathrm{Var}/n}`; from 0 when unbiased.
    variance : (k,) ndarray
        :math:`\mathrm{Var} = \mathbb{E}\|g\|^2 - \|\mathbb{E}g\|^2`, exact.
    bias_norm : (k,) ndarray
        :math:`\|\mathbb{E}g - \nabla J\|`, exact.
    unbiased : (k,) bool ndarray
    seed : int or -1
        The seed of the run (-1 when the caller passed a Generator or nothing).
    """

    title: str
    labels: np.ndarray
    names: np.ndarray
    n: np.ndarray
    error: np.ndarray
    band: np.ndarray
    band_low: np.ndarray
    band_high: np.ndarray
    variance: np.ndarray
    bias_norm: np.ndarray
    unbiased: np.ndarray
    seed: int


@dataclass(frozen=True)
class MSEBudgetData(FigureData):
    r"""Mean squared error per budget of transitions, :math:`\|b\|^2 + \mathrm{Var}\,\mathbb{E}[L]/B`.

    Attributes
    ----------
    title : str
    budget : (q,) ndarray
        Budgets B (transitions).
    labels : (k,) str ndarray
    mse : (k, q) ndarray
        One row per estimator in ``labels``.
    bias_sq, variance, expected_length : (k,) ndarray
        The exact pieces of each row.
    scan_horizon : (h,) int ndarray
        All GPOMDP horizons scanned for the optimum.
    scan_mse : (h, q) ndarray
        GPOMDP's MSE for each scanned horizon and budget.
    best_horizon : (q,) int ndarray
        :math:`\arg\min_H` of GPOMDP's MSE at each budget (over ``scan_horizon``).
    best_mse : (q,) ndarray
        The minimal GPOMDP MSE at each budget.
    """

    title: str
    budget: np.ndarray
    labels: np.ndarray
    mse: np.ndarray
    bias_sq: np.ndarray
    variance: np.ndarray
    expected_length: np.ndarray
    scan_horizon: np.ndarray
    scan_mse: np.ndarray
    best_horizon: np.ndarray
    best_mse: np.ndarray


# ----------------------------------------------------------------------------- helpers
def _new_figure(width: float, height: float) -> Figure:
    fig = Figure(figsize=(width, height), layout="constrained")
    FigureCanvasAgg(fig)  # headless: rendered by Agg, never by a GUI backend
    return fig


def _grid(values, name: str, low: float, high: float, closed_high: bool) -> np.ndarray:
    arr = np.asarray(values, dtype=np.float64).ravel()
    if arr.size < 1 or not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be a non-empty array of finite numbers")
    bad = (arr < low) | ((arr > high) if closed_high else (arr >= high))
    if np.any(bad):
        rng_txt = f"[{low}, {high}]" if closed_high else f"[{low}, {high})"
        raise ValueError(f"{name} must lie in {rng_txt}; got {float(arr[bad][0])!r}")
    return arr


def _positive_int(value, name: str, minimum: int = 1) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < minimum:
        raise ValueError(f"{name} is {value!r}, expected an integer >= {minimum}")
    return int(value)


def _bias_norm(moments, grad: np.ndarray) -> float:
    return float(np.linalg.norm(np.asarray(moments.mean, dtype=np.float64) - grad))


def _variance(moments) -> float:
    mean = np.asarray(moments.mean, dtype=np.float64)
    return float(moments.second_moment - mean @ mean)


def _mse(bias_sq: float, variance: float, expected_length: float, budget) -> np.ndarray:
    r"""MSE of the gradient averaged over ``B`` transitions: :math:`\|b\|^2 + \mathrm{Var}\,\mathbb{E}[L]/B`.

    With :math:`m = B/\mathbb{E}[L]` independent trajectories the average has mean
    :math:`\mathbb{E}g` and covariance trace :math:`\mathrm{Var}/m` (eq. (32) in batch form); the
    formula is :func:`upg_theory.checks.mse_budget.mse`.
    """
    from upg_theory.checks.mse_budget import mse

    return np.asarray(mse(bias_sq, variance, expected_length, budget), dtype=np.float64)


def _mse_row(moments, grad, budget) -> np.ndarray:
    b = _bias_norm(moments, grad)
    return _mse(b * b, _variance(moments), float(moments.expected_length), budget)


# ----------------------------------------------------------------------------- 1. tightness
def tightness_data(mdp: FiniteMDP | None = None, policy=None, alphas=None, gammas=None,
                   n_alpha: int = 25, n_gamma: int = 25) -> TightnessData:
    r"""Exact :math:`\mathbb{E}\|g\|^2/\nu` of α-UGPOMDP and α-QPGT over an (α, γ) grid (Thm. 8).

    For every cell the MDP's discount factor is replaced (same kernel, rewards and initial
    distribution) and the exact second moment of one trajectory's estimate is divided by the bound of eq. (29):

    .. math::
        \nu_{\alpha\text{-UGPOMDP}} = G^2 r_{\max}^2 f_1(\gamma^\alpha), \qquad
        \nu_{\alpha\text{-QPGT}} = \frac{G^2 r_{\max}^2 f_2(\gamma^\alpha)}{(1-\gamma)^2},

    with :math:`f_1, f_2` of eqs. (30), (31), :math:`G^2` of Assumption 5 at the policy and
    :math:`r_{\max} = \max|r|`. Theorem 8 asserts a ratio of at most 1 in every cell.

    Parameters
    ----------
    mdp : FiniteMDP, optional
        Default :func:`default_mdp`; its own gamma is not used.
    policy : SoftmaxPolicy or LogLinearPolicy, optional
        Default :func:`default_policy`.
    alphas : array_like, optional
        Values in [0, 1); default ``linspace(0, 0.95, n_alpha)``.
    gammas : array_like, optional
        Values in [0, 1); default ``linspace(0.9, 0.99, n_gamma)`` (the γ-range of Fig. 1).
    n_alpha, n_gamma : int
        Grid sizes when ``alphas`` / ``gammas`` are not given (default 25 x 25).

    Returns
    -------
    TightnessData
    """
    from upg_theory import bounds

    mdp, policy = _resolve(mdp, policy)
    a = (np.linspace(0.0, 0.95, _positive_int(n_alpha, "n_alpha")) if alphas is None
         else _grid(alphas, "alphas", 0.0, 1.0, closed_high=False))
    g = (np.linspace(0.9, 0.99, _positive_int(n_gamma, "n_gamma")) if gammas is None
         else _grid(gammas, "gammas", 0.0, 1.0, closed_high=False))
    G2, _ = els_constants(policy)
    r_max = mdp.r_max
    est = _estimators()
    m_u = np.empty((g.size, a.size))
    m_q = np.empty((g.size, a.size))
    for i, gi in enumerate(g):
        mdp_g = mdp.with_gamma(float(gi))
        for j, aj in enumerate(a):
            m_u[i, j] = est.make("alpha_ugpomdp", alpha=float(aj)).moments(mdp_g, policy).second_moment
            m_q[i, j] = est.make("alpha_qpgt", alpha=float(aj)).moments(mdp_g, policy).second_moment
    A, Gm = np.meshgrid(a, g)
    nu_u = np.asarray(bounds.nu("alpha_ugpomdp", Gm, alpha=A, G2=G2, r_max=r_max), dtype=np.float64)
    nu_q = np.asarray(bounds.nu("alpha_qpgt", Gm, alpha=A, G2=G2, r_max=r_max), dtype=np.float64)
    with np.errstate(divide="ignore", invalid="ignore"):
        ratio_u = m_u / nu_u
        ratio_q = m_q / nu_q
    title = (r"Tightness of Theorem 8: exact $\mathbb{E}\|g\|^2/\nu$, "
             r"$\nu$ of eq. (29) with $f_1$ (30) and $f_2$ (31)")
    return TightnessData(title=title, alpha=a, gamma=g, second_moment_ugpomdp=m_u, nu_ugpomdp=nu_u,
                         ratio_ugpomdp=ratio_u, second_moment_qpgt=m_q, nu_qpgt=nu_q,
                         ratio_qpgt=ratio_q, G2=float(G2), r_max=float(r_max))


#: Fewest labelled ticks on a colour bar of ``tightness``.
MIN_COLORBAR_TICKS = 5


def colorbar_ticks(lo: float, hi: float, n_min: int = MIN_COLORBAR_TICKS) -> np.ndarray:
    """Round tick values in ``[lo, hi]``, at least ``n_min`` of them where the range allows.

    Over a decade or more: 1, 2, 5 x 10^k (then 1, 2, 3, 5, 7 x 10^k, then every integer
    mantissa, if too few); within a decade: evenly spaced round numbers (``MaxNLocator``).

    Parameters
    ----------
    lo, hi : float
        The colour scale's limits, ``0 < lo < hi``.
    n_min : int

    Returns
    -------
    ndarray
    """
    from matplotlib.ticker import MaxNLocator

    if hi / lo >= 10.0:
        decades = np.arange(math.floor(math.log10(lo)), math.ceil(math.log10(hi)) + 1)
        for mantissas in ((1, 2, 5), (1, 2, 3, 5, 7), tuple(range(1, 10))):
            t = np.array([m * 10.0 ** k for k in decades for m in mantissas])
            t = t[(t >= lo * (1 - 1e-9)) & (t <= hi * (1 + 1e-9))]
            if t.size >= n_min:
                return t
        return t
    for nbins in range(n_min + 1, 3 * n_min):
        t = MaxNLocator(nbins=nbins, steps=[1, 2, 5, 10]).tick_values(lo, hi)
        t = t[(t >= lo * (1 - 1e-9)) & (t <= hi * (1 + 1e-9))]
        if t.size >= n_min:
            return t
    return t


def _tick_text(values: np.ndarray) -> list[str]:
    """The shortest ``%g`` labels that tell the ticks apart (×10ᵏ outside [10⁻³, 10⁴))."""
    from .ticks import superscript

    def one(v, digits):
        if v == 0 or 1e-3 <= abs(v) < 1e4:
            return f"{v:.{digits}g}"
        k = math.floor(math.log10(abs(v)))
        return f"{v / 10.0 ** k:.{digits}g}×10{superscript(k)}"

    for digits in range(1, 17):
        labels = [one(float(v), digits) for v in values]
        if len(set(labels)) == len(labels):
            return labels
    return labels


def _set_colorbar_ticks(bar, lo: float, hi: float) -> None:
    """Label the colour bar at :func:`colorbar_ticks` (no minor ticks)."""
    from matplotlib.ticker import FixedFormatter, FixedLocator, NullLocator

    t = colorbar_ticks(lo, hi)
    axis = bar.ax.yaxis
    axis.set_major_locator(FixedLocator(t))
    axis.set_major_formatter(FixedFormatter(_tick_text(t)))
    axis.set_minor_locator(NullLocator())


def tightness_figure(data: TightnessData) -> Figure:
    """Two heat maps of the tightness ratio (α-UGPOMDP left, α-QPGT right), log colour scale.

    Parameters
    ----------
    data : TightnessData

    Returns
    -------
    matplotlib.figure.Figure
    """
    fig = _new_figure(11.0, 4.4)
    axes = fig.subplots(1, 2)
    panels = [(data.ratio_ugpomdp, r"$\alpha$-UGPOMDP: $\mathbb{E}\|g\|^2 / (G^2 r_{\max}^2 f_1(\gamma^\alpha))$"),
              (data.ratio_qpgt, r"$\alpha$-QPGT: $\mathbb{E}\|g\|^2 / (G^2 r_{\max}^2 f_2(\gamma^\alpha)/(1-\gamma)^2)$")]
    for ax, (ratio, label) in zip(axes, panels):
        finite = ratio[np.isfinite(ratio) & (ratio > 0)]
        lo = float(finite.min()) if finite.size else 1e-3
        hi = float(finite.max()) if finite.size else 1.0
        if hi <= lo:
            hi = lo * 1.0001
        if data.alpha.size > 1 and data.gamma.size > 1:
            mesh = ax.pcolormesh(data.alpha, data.gamma, ratio, shading="nearest",
                                 norm=LogNorm(vmin=lo, vmax=hi), cmap="viridis")
            if lo < 1.0 < hi:
                ax.contour(data.alpha, data.gamma, ratio, levels=[1.0], colors="red")
        else:
            mesh = ax.scatter(np.broadcast_to(data.alpha, ratio.shape),
                              np.broadcast_to(data.gamma[:, None], ratio.shape), c=ratio,
                              norm=LogNorm(vmin=lo, vmax=hi), cmap="viridis")
        bar = fig.colorbar(mesh, ax=ax, label=r"$\mathbb{E}\|g\|^2/\nu$")
        _set_colorbar_ticks(bar, lo, hi)
        ax.set_xlabel(r"$\alpha$")
        ax.set_ylabel(r"$\gamma$")
        ax.set_title(f"{label}\nmax ratio {hi:.3g}", fontsize=9)
    fig.suptitle(data.title, fontsize=10)
    plain_log_tick_labels(fig)
    return fig


# ----------------------------------------------------------------------------- 2. bias
def _default_horizons(gamma: float, n_max: int = 100) -> np.ndarray:
    """1 ... H_max with gamma^H_max <= 1e-15 (bias at rounding level), at most ``n_max`` points.

    H_max is capped at 2000 (gamma > 0.983 then stops above the rounding level).
    """
    if gamma == 0.0:
        h_max = 2
    else:
        h_max = int(min(2000, max(2, math.ceil(math.log(1e-15) / math.log(gamma)))))
    return np.unique(np.round(np.linspace(1, h_max, min(h_max, n_max))).astype(np.int64))


def _horizons(values, name: str) -> np.ndarray:
    arr = np.asarray(values)
    if arr.ndim != 1 or arr.size < 1 or not np.issubdtype(arr.dtype, np.integer) or np.any(arr < 1):
        raise ValueError(f"{name} must be a non-empty 1-d array of integers >= 1")
    return np.unique(arr.astype(np.int64))


def bias_data(mdp: FiniteMDP | None = None, policy=None, horizons=None) -> BiasData:
    r"""Exact truncation bias of GPOMDP (eq. 7) against H, and the zero bias of UGPOMDP (Lemma 1).

    .. math::
        b(H) = \Big\|\mathbb{E}\Big[\sum_{t=0}^{H-1}\gamma^t r_t\sum_{t'\le t}\nabla\log\pi(a_{t'}|s_{t'})\Big]
               - \nabla J\Big\|,
        \qquad \text{reference } b(1)\,\gamma^{H-1}.

    Parameters
    ----------
    mdp : FiniteMDP, optional
    policy : SoftmaxPolicy or LogLinearPolicy, optional
    horizons : array_like of int, optional
        Default: up to 100 horizons from 1 to the first H with :math:`\gamma^H \le 10^{-15}`
        (at most 2000). H = 1 is always added, since the reference is matched there.

    Returns
    -------
    BiasData
    """
    mdp, policy = _resolve(mdp, policy)
    gamma = mdp.gamma
    H = _default_horizons(gamma) if horizons is None else _horizons(horizons, "horizons")
    H = np.union1d(H, [1]).astype(np.int64)
    est = _estimators()
    grad = np.asarray(policy_gradient(mdp, policy), dtype=np.float64)
    bias, _ = _gpomdp_table(mdp, policy, H, grad)
    # gamma**(H - 1) without 0**0 trouble: the reference equals b(1) at H = 1 exactly
    reference = bias[0] * np.power(gamma, (H - 1).astype(np.float64))
    b_u = _bias_norm(est.make("ugpomdp").moments(mdp, policy), grad)
    gnorm = float(np.linalg.norm(grad))
    title = (r"Truncation bias of GPOMDP (eq. 7) vs $\gamma^H$; UGPOMDP (eq. 11) "
             r"is unbiased (Lemma 1)")
    return BiasData(title=title, horizon=H, bias_gpomdp=bias, reference=reference,
                    bias_ugpomdp=b_u, rounding_level=float(_EPS * max(gnorm, 1e-300)),
                    grad_norm=gnorm, gamma=float(gamma))


#: Colour of the rounding-level line of ``bias`` (black: it must show between UGPOMDP's markers).
ROUNDING_COLOR = "black"
#: UGPOMDP's bias is drawn as markers only, about this many across the horizon axis.
_UGPOMDP_MARKERS = 12


def _bias_ylim(data: BiasData) -> tuple[float, float]:
    """A decade below the lowest drawn level (so no level sits on the frame) to 3 x the top."""
    values = np.concatenate([data.bias_gpomdp, data.reference,
                             [data.bias_ugpomdp, data.rounding_level]])
    positive = values[np.isfinite(values) & (values > 0)]
    return float(positive.min()) / 10.0, float(positive.max()) * 3.0


def bias_figure(data: BiasData) -> Figure:
    r"""Bias of GPOMDP against H on a log axis, the γ^H reference and UGPOMDP's rounding-level bias.

    UGPOMDP's bias (constant in H) is drawn as red markers without a line, above the black dotted
    rounding level :math:`\epsilon_{\mathrm{mach}}\|\nabla J\|`, so the rounding level shows
    between the markers even where the two coincide. The y range ends a decade below the lowest
    level, so neither lies on the frame. A bias of exactly 0 is named in the legend and drawn at
    the bottom of the axes.

    Parameters
    ----------
    data : BiasData

    Returns
    -------
    matplotlib.figure.Figure
    """
    fig = _new_figure(7.0, 4.6)
    ax = fig.subplots()
    lo, hi = _bias_ylim(data)
    ax.set_ylim(lo, hi)
    positive = np.where(data.bias_gpomdp > 0, data.bias_gpomdp, np.nan)
    ax.semilogy(data.horizon, positive, "o-", ms=3,
                label=r"GPOMDP($H$): $\|\mathbb{E}[g_H] - \nabla J\|$ (exact)")
    ax.semilogy(data.horizon, np.where(data.reference > 0, data.reference, np.nan), "--",
                color="gray", label=r"$\gamma^{H}$ (scaled to agree at $H = 1$)")
    ax.axhline(data.rounding_level, color=ROUNDING_COLOR, lw=1.0, ls=":", zorder=2.5,
               label=r"rounding level $\epsilon_{\mathrm{mach}}\|\nabla J\|$")
    level = data.bias_ugpomdp if data.bias_ugpomdp > 0 else lo
    step = max(1, data.horizon.size // _UGPOMDP_MARKERS)
    txt = f"{data.bias_ugpomdp:.1e}" if data.bias_ugpomdp > 0 else "exactly 0 (drawn at the bottom)"
    ax.plot(data.horizon, np.full(data.horizon.size, level), linestyle="None", marker="s",
            ms=5, color="C3", markevery=(step // 2, step), zorder=3, clip_on=False,
            label=f"UGPOMDP: bias {txt} (zero up to rounding)")
    ax.set_xlabel("horizon $H$")
    ax.set_ylabel(r"$\|$bias$\|$")
    ax.set_title(f"{data.title}\n" + rf"$\gamma$ = {data.gamma:g}, $\|\nabla J\|$ = {data.grad_norm:.3g}",
                 fontsize=9)
    ax.legend(fontsize=8, loc="upper right")
    plain_log_tick_labels(fig)
    return fig


# ----------------------------------------------------------------------------- 3. mc_convergence
def _default_mc_estimators(gamma: float):
    h_eff = max(1, int(round(1.0 / (1.0 - gamma))))
    return [("ugpomdp", {}, "UGPOMDP"),
            ("alpha_ugpomdp", {"alpha": 0.5}, r"$\alpha$-UGPOMDP ($\alpha$=0.5)"),
            ("qpgt", {}, "Q-PGT"),
            ("rpg", {}, r"RPG ($\alpha$-QPGT, $\alpha$=1/2)"),
            ("gpomdp", {"horizon": h_eff}, f"GPOMDP (H={h_eff}, biased)")]


#: Engine backend of the default estimators of ``mc_convergence``. The samples are bitwise the same
#: with either backend (:meth:`upg_theory.estimators.Estimator.with_backend`); for the 5 x 20 000
#: trajectories of this figure, loading numba's compiled kernels costs more CPU time (~0.3 s)
#: than they save.
MC_BACKEND = "numpy"


def _checkpoints(n: int, n_points: int) -> np.ndarray:
    return np.unique(np.round(np.geomspace(1, n, min(n, n_points))).astype(np.int64))


def mc_convergence_data(mdp: FiniteMDP | None = None, policy=None, n: int = 20_000, rng=None,
                        estimators=None, n_points: int = 60) -> MCConvergenceData:
    r"""Running-mean error of seeded samples of each estimator, beside its exact RMS error.

    For the first ``n`` i.i.d. single-trajectory estimates :math:`g_1, \dots, g_n` the running
    mean :math:`\bar g_k` has

    .. math::
        \mathbb{E}\|\bar g_k - \nabla J\|^2 = \|b\|^2 + \frac{\mathrm{Var}}{k}, \qquad
        \mathrm{Var} = \mathbb{E}\|g\|^2 - \|\mathbb{E}g\|^2,

    with :math:`b = 0` for UGPOMDP, α-UGPOMDP, Q-PGT and RPG (Lemmas 1, 2), so the band is
    :math:`\sqrt{\mathrm{Var}/k}` for those.

    Parameters
    ----------
    mdp : FiniteMDP, optional
    policy : SoftmaxPolicy or LogLinearPolicy, optional
    n : int
        Trajectories per estimator (default 20 000).
    rng : None, int, SeedSequence or Generator
        Root of the randomness; the estimators get independent streams from
        ``SeedSequence.spawn``.
    estimators : list of (name, params, label), optional
        Default: UGPOMDP, α-UGPOMDP (α = 0.5), Q-PGT, RPG and GPOMDP with
        H = round(1/(1 - γ)). Each is drawn with the engine backend :data:`MC_BACKEND` unless its
        params name a ``backend`` (the samples are the same with any).
    n_points : int
        Number of log-spaced checkpoints (default 60).

    Returns
    -------
    MCConvergenceData
    """
    mdp, policy = _resolve(mdp, policy)
    n = _positive_int(n, "n")
    n_points = _positive_int(n_points, "n_points", 2)
    specs = _default_mc_estimators(mdp.gamma) if estimators is None else list(estimators)
    if not specs:
        raise ValueError("estimators must name at least one estimator")
    seed = int(rng) if isinstance(rng, (int, np.integer)) and not isinstance(rng, bool) else -1
    if isinstance(rng, np.random.Generator):
        children = rng.spawn(len(specs))
    elif isinstance(rng, np.random.SeedSequence):
        children = rng.spawn(len(specs))
    else:
        children = np.random.SeedSequence(rng).spawn(len(specs))
    est_mod = _estimators()
    grad = np.asarray(policy_gradient(mdp, policy), dtype=np.float64)
    ks = _checkpoints(n, n_points)
    errors, bands, sds, variances, biases, unbiased = [], [], [], [], [], []
    for (name, params, _label), child in zip(specs, children):
        est = est_mod.make(name, **({"backend": MC_BACKEND} | params))
        mom = est.moments(mdp, policy)
        var = _variance(mom)
        b = _bias_norm(mom, grad)
        grads = np.asarray(est.sample(mdp, policy, n, rng=child).grads, dtype=np.float64)
        running = np.cumsum(grads, axis=0)[ks - 1] / ks[:, None]
        errors.append(np.linalg.norm(running - grad, axis=1))
        bands.append(np.sqrt(b * b + max(var, 0.0) / ks))
        sds.append(np.sqrt(max(var, 0.0) / ks))
        variances.append(var)
        biases.append(b)
        unbiased.append(bool(getattr(est, "unbiased", name != "gpomdp")))
    title = (r"Monte Carlo convergence: $\|\bar g_n - \nabla J\|$ vs exact "
             r"$\sqrt{\|b\|^2 + \mathrm{Var}/n}$, Var $= \mathbb{E}\|g\|^2 - \|\mathbb{E}g\|^2$ (Lemmas 1-2)")
    centre, sd = np.array(biases)[:, None], np.array(sds)
    return MCConvergenceData(title=title, labels=np.array([s[2] for s in specs]),
                             names=np.array([s[0] for s in specs]), n=ks,
                             error=np.array(errors), band=np.array(bands),
                             band_low=np.maximum(centre - sd, 0.0), band_high=centre + sd,
                             variance=np.array(variances), bias_norm=np.array(biases),
                             unbiased=np.array(unbiased), seed=seed)


def _mc_panel_axes(fig, k: int):
    """``k`` panels in rows of at most three, the last row centred: no empty panel.

    Each panel spans two columns of a grid six columns wide, so a short last row starts one
    column in per missing panel.
    """
    ncols = min(3, k)
    nrows = int(math.ceil(k / ncols))
    gs = fig.add_gridspec(nrows, 2 * ncols)
    axes = []
    for i in range(k):
        row, col = divmod(i, ncols)
        in_row = min(ncols, k - row * ncols)
        start = 2 * col + (ncols - in_row)
        axes.append(fig.add_subplot(gs[row, start:start + 2]))
    return axes


def _mc_ylim(data: MCConvergenceData) -> tuple[float, float]:
    """Shared y range: a factor 2 (0.3 decades) beyond every drawn positive value."""
    values = np.concatenate([data.error.ravel(), data.band.ravel(), data.band_high.ravel(),
                             data.band_low.ravel()])
    positive = values[values > 0]
    if positive.size == 0:
        return 1e-12, 1.0
    return float(positive.min()) / 2.0, float(positive.max()) * 2.0


def mc_convergence_figure(data: MCConvergenceData) -> Figure:
    r"""One log-log panel per estimator: running-mean error, exact RMS error and ±√(Var/n) band.

    The shaded band is :math:`\|b\| \pm \sqrt{\mathrm{Var}/n}` (``data.band_low`` to
    ``data.band_high``), from 0 (the bottom of the panel) for the unbiased estimators; the
    dashed curve is the exact RMS error :math:`\sqrt{\|b\|^2 + \mathrm{Var}/n}`. Panels come in
    rows of three with the last row centred (no empty panel) and share one legend below them;
    the seed is named once, in the title.

    Parameters
    ----------
    data : MCConvergenceData

    Returns
    -------
    matplotlib.figure.Figure
    """
    k = len(data.labels)
    ncols = min(3, k)
    fig = _new_figure(4.0 * ncols, 3.1 * int(math.ceil(k / ncols)) + 0.6)
    lo, hi = _mc_ylim(data)
    handles = {}
    for i, ax in enumerate(_mc_panel_axes(fig, k)):
        ax.set_yscale("log")
        ax.set_xscale("log")
        ax.set_ylim(lo, hi)
        h = ax.fill_between(data.n, np.maximum(data.band_low[i], lo), data.band_high[i],
                            color="C0", alpha=0.18, lw=0)
        handles.setdefault(r"exact $\|b\| \pm \sqrt{\mathrm{Var}/n}$ (from 0 when unbiased)", h)
        [h] = ax.plot(data.n, data.band[i], "--", color="C0")
        handles.setdefault(r"exact RMS error $\sqrt{\|b\|^2+\mathrm{Var}/n}$", h)
        [h] = ax.plot(data.n, np.maximum(data.error[i], lo), "-", color="C1", lw=1.2)
        handles.setdefault(r"$\|\bar g_n - \nabla J\|$ (samples)", h)
        if not data.unbiased[i] and data.bias_norm[i] > 0:
            h = ax.axhline(data.bias_norm[i], color="C3", lw=0.8, ls=":")
            handles.setdefault(r"$\|b\|$ (biased estimators)", h)
        ax.set_title(str(data.labels[i]), fontsize=9)
        ax.set_xlabel("trajectories $n$")
        ax.set_ylabel("error")
    fig.legend(list(handles.values()), list(handles), loc="outside lower center",
               ncols=len(handles), fontsize=8)
    seed_txt = f", one run, seed {data.seed}" if data.seed >= 0 else ", one run"
    fig.suptitle(data.title + seed_txt, fontsize=10)
    plain_log_tick_labels(fig)
    return fig


# ----------------------------------------------------------------------------- 4. mse_budget
def mse_budget_data(mdp: FiniteMDP | None = None, policy=None, budgets=None, horizons=None,
                    alphas=(0.25, 0.5, 0.75), scan_horizons=None) -> MSEBudgetData:
    r"""MSE of the gradient averaged over B transitions, for biased and unbiased estimators.

    Each row is :math:`\|\mathbb{E}g - \nabla J\|^2 + \mathrm{Var}\,\mathbb{E}[L]/B` (see
    :func:`upg_theory.checks.mse_budget.mse`) with exact moments: GPOMDP(H) (eq. 7, :math:`L = H`) at several H,
    UGPOMDP (eq. 11), α-UGPOMDP (eq. 12) for each α in ``alphas``, Q-PGT (eq. 9) and RPG
    (eq. 13, α = 1/2); the random-horizon lengths are those of Lemmas 1-2
    (Q-PGT family: :math:`H_1 + H_2 - 1`).

    Parameters
    ----------
    mdp : FiniteMDP, optional
    policy : SoftmaxPolicy or LogLinearPolicy, optional
    budgets : array_like, optional
        Budgets B > 0; default ``geomspace(10, 1e7, 61)``.
    horizons : array_like of int, optional
        GPOMDP horizons drawn as curves; default ``H_eff * (1/2, 1, 2, 4)`` rounded, with
        ``H_eff = 1/(1 - gamma)``.
    alphas : sequence of float
        α values of α-UGPOMDP (default 0.25, 0.5, 0.75).
    scan_horizons : array_like of int, optional
        Horizons searched for GPOMDP's optimal H per budget; default every H from 1 to the first
        H with :math:`\gamma^H \le 10^{-15}` (at most 2000).

    Returns
    -------
    MSEBudgetData
    """
    mdp, policy = _resolve(mdp, policy)
    gamma = mdp.gamma
    B = (np.geomspace(10.0, 1e7, 61) if budgets is None
         else _grid(budgets, "budgets", np.finfo(np.float64).tiny, np.inf, closed_high=False))
    h_eff = 1.0 / (1.0 - gamma)
    H_curves = (np.unique(np.maximum(1, np.round(h_eff * np.array([0.5, 1.0, 2.0, 4.0])))).astype(np.int64)
                if horizons is None else _horizons(horizons, "horizons"))
    if scan_horizons is None:
        h_max = _default_horizons(gamma, n_max=10**9)[-1]
        H_scan = np.arange(1, h_max + 1, dtype=np.int64)
    else:
        H_scan = _horizons(scan_horizons, "scan_horizons")
    alpha_arr = _grid(alphas, "alphas", 0.0, 1.0, closed_high=False) if len(alphas) else np.empty(0)
    est = _estimators()
    grad = np.asarray(policy_gradient(mdp, policy), dtype=np.float64)

    # GPOMDP: one backward recursion gives every horizon (curves and scan)
    H_all = np.union1d(H_curves, H_scan)
    g_bias, g_var = _gpomdp_table(mdp, policy, H_all, grad)
    g_index = {int(h): k for k, h in enumerate(H_all)}

    labels, rows, b2s, vs, lens = [], [], [], [], []
    for h in H_curves:
        k = g_index[int(h)]
        labels.append(f"GPOMDP (H={h})")
        b2s.append(float(g_bias[k] ** 2))
        vs.append(float(g_var[k]))
        lens.append(float(h))
        rows.append(_mse(b2s[-1], vs[-1], lens[-1], B))
    specs = [("UGPOMDP", "ugpomdp", {})]
    specs += [(rf"$\alpha$-UGPOMDP ($\alpha$={a:g})", "alpha_ugpomdp", {"alpha": float(a)})
              for a in alpha_arr]
    specs += [("Q-PGT", "qpgt", {}), (r"RPG ($\alpha$-QPGT, $\alpha$=1/2)", "rpg", {})]
    for label, name, params in specs:
        m = est.make(name, **params).moments(mdp, policy)
        b = _bias_norm(m, grad)
        labels.append(label)
        b2s.append(b * b)
        vs.append(_variance(m))
        lens.append(float(m.expected_length))
        rows.append(_mse_row(m, grad, B))
    idx = np.array([g_index[int(h)] for h in H_scan])
    scan = np.array([_mse(g_bias[k] ** 2, g_var[k], float(H_all[k]), B) for k in idx])
    best = np.argmin(scan, axis=0)
    title = (r"MSE per budget of $B$ transitions: $\|b\|^2 + \mathrm{Var}\,\mathbb{E}[\mathrm{length}]/B$ "
             r"(eq. 32, $m = B/\mathbb{E}[\mathrm{length}]$)")
    return MSEBudgetData(title=title, budget=B, labels=np.array(labels),
                         mse=np.array(rows), bias_sq=np.array(b2s), variance=np.array(vs),
                         expected_length=np.array(lens), scan_horizon=H_scan, scan_mse=scan,
                         best_horizon=H_scan[best], best_mse=scan[best, np.arange(B.size)])


#: Most series (curves, or points of one dot chart) drawn in one panel of ``mse_budget``.
MSE_MAX_SERIES_PER_PANEL = 6


def _is_gpomdp(label) -> bool:
    return str(label).startswith("GPOMDP")


def _mse_curves_panel(ax, data: MSEBudgetData) -> None:
    """GPOMDP(H) at its horizons, its best H per budget and UGPOMDP: MSE against budget."""
    import matplotlib

    g_rows = [k for k, lab in enumerate(data.labels) if _is_gpomdp(lab)]
    greys = matplotlib.colormaps["Greys"]
    for i, k in enumerate(g_rows):
        ax.loglog(data.budget, data.mse[k], "-", lw=1.3, label=str(data.labels[k]),
                  color=greys(0.35 + 0.65 * i / max(1, len(g_rows) - 1)))
    ax.loglog(data.budget, data.best_mse, ":", color="C3", lw=1.8, label="GPOMDP, best $H$ per budget")
    for k, lab in enumerate(data.labels):
        if str(lab) == "UGPOMDP":
            ax.loglog(data.budget, data.mse[k], "--", color="C0", lw=1.8, label="UGPOMDP (unbiased)")
    ax.set_xlabel("budget $B$ (transitions)")
    ax.set_ylabel(r"MSE $\mathbb{E}\|\hat G_B - \nabla J\|^2$")
    ax.set_title("(a) truncated GPOMDP($H$) against UGPOMDP", fontsize=9)
    ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.15), ncols=2, fontsize=7)


def _mse_unbiased_panel(ax, data: MSEBudgetData) -> None:
    r"""Dot chart of :math:`B \cdot \mathrm{MSE} = \mathrm{Var}\,\mathbb{E}[L]` of the unbiased rows.

    Their MSE curves are parallel lines :math:`\mathrm{Var}\,\mathbb{E}[L]/B` that nearly
    coincide on a log-log plot; the constant itself tells them apart.
    """
    rows = [k for k, lab in enumerate(data.labels) if not _is_gpomdp(lab)]
    value = data.variance[rows] * data.expected_length[rows]
    pos = np.arange(len(rows))[::-1]
    ax.semilogx(value, pos, "o", color="C0", ms=6)
    for v, y in zip(value, pos):
        ax.annotate(f"{v:,.0f}", (v, y), xytext=(6, 0), textcoords="offset points", va="center",
                    fontsize=7)
    ax.set_yticks(pos, [str(data.labels[k]) for k in rows], fontsize=8)
    ax.set_ylim(pos.min() - 0.6, pos.max() + 0.6)
    lo, hi = float(value.min()), float(value.max())
    ax.set_xlim(lo / 2.0, hi * 4.0)  # room for the value printed right of each dot
    ax.set_xlabel(r"$B\cdot$MSE $= \mathrm{Var}\,\mathbb{E}[\mathrm{length}]$")
    ax.set_title("(b) unbiased: MSE $= \\mathrm{Var}\\,\\mathbb{E}[\\mathrm{length}]/B$", fontsize=9)


def mse_budget_figure(data: MSEBudgetData) -> Figure:
    r"""MSE against budget in three small panels, at most six series each.

    (a) GPOMDP(H) at the drawn horizons, GPOMDP at its MSE-optimal H per budget, and UGPOMDP;
    (b) the unbiased estimators' constant :math:`B\cdot\mathrm{MSE} = \mathrm{Var}\,\mathbb{E}[L]`
    as a dot chart (their MSE curves are parallel and nearly coincide, e.g. Q-PGT and RPG);
    (c) GPOMDP's MSE-optimal horizon against budget. Every row of ``data`` is drawn once, in (a)
    or (b).

    Parameters
    ----------
    data : MSEBudgetData

    Returns
    -------
    matplotlib.figure.Figure
    """
    fig = _new_figure(13.0, 4.9)
    ax, ax_u, ax2 = fig.subplots(1, 3, width_ratios=[1.5, 1.1, 1.0])
    _mse_curves_panel(ax, data)
    if any(not _is_gpomdp(lab) for lab in data.labels):
        _mse_unbiased_panel(ax_u, data)
    else:
        ax_u.set_visible(False)
    ax2.semilogx(data.budget, data.best_horizon, "k.-", ms=3)
    ax2.set_xlabel("budget $B$ (transitions)")
    ax2.set_ylabel("MSE-optimal GPOMDP horizon $H$")
    ax2.set_title(r"(c) $\arg\min_H$ MSE of GPOMDP($H$)", fontsize=9)
    fig.suptitle(data.title, fontsize=10)
    plain_log_tick_labels(fig)
    return fig


# ----------------------------------------------------------------------------- registry
@dataclass(frozen=True)
class ExactFigure:
    """A registered exact-data figure: its data function and its figure builder.

    Attributes
    ----------
    name : str
        Registry key and output file stem.
    data : callable
        ``data(mdp=None, policy=None, **options)`` (plus ``rng=`` when ``random``) -> FigureData.
    figure : callable
        ``figure(data) -> matplotlib.figure.Figure``.
    random : bool
        Whether ``data`` draws samples (then it takes ``rng``).
    description : str
    """

    name: str
    data: Callable[..., FigureData]
    figure: Callable[[FigureData], Figure]
    random: bool
    description: str

    def build(self, mdp=None, policy=None, rng=None, **options) -> tuple[FigureData, Figure]:
        """Compute the data and draw the figure: ``(data, fig)``."""
        if self.random:
            options["rng"] = rng
        d = self.data(mdp=mdp, policy=policy, **options)
        return d, self.figure(d)


#: The exact-data figures by name.
EXACT_FIGURES: dict[str, ExactFigure] = {
    "tightness": ExactFigure("tightness", tightness_data, tightness_figure, False,
                             "exact E||g||^2 / nu of alpha-UGPOMDP and alpha-QPGT over (alpha, gamma)"),
    "bias": ExactFigure("bias", bias_data, bias_figure, False,
                        "truncation bias of GPOMDP(H) vs gamma^H; UGPOMDP unbiased"),
    "mc_convergence": ExactFigure("mc_convergence", mc_convergence_data, mc_convergence_figure, True,
                                  "running-mean error of sampled estimators vs exact sqrt(Var/n)"),
    "mse_budget": ExactFigure("mse_budget", mse_budget_data, mse_budget_figure, False,
                              "MSE per budget of transitions: bias^2 + Var E[length] / B"),
}
