r"""Constants and bounds of the paper, as pure functions of ``gamma``, ``alpha``, ``G2``, ``F``, ``r_max``.

Every function accepts Python scalars or NumPy arrays (broadcast against each other) and
returns float64 (a NumPy scalar for scalar input).  All closed forms are evaluated in a form
that is free of cancellation on the whole domain ``gamma in [0, 1)``, ``alpha in [0, 1)``,
including ``alpha = 0`` exactly and ``gamma -> 1``.  The printed forms of eqs. (30) and (31)
are kept as :func:`f1_printed` and :func:`f2_printed` for reference.

Notation: ``G2`` is :math:`G^2` and ``F`` is :math:`F` of Assumption 5 (eq. 18), ``r_max`` bounds
:math:`|r(s, a)|`, and ``J_gap`` is :math:`J^\star - J^{(0)}`.

The quantities implemented are

* :func:`f1`, :func:`f2` -- eqs. (30), (31) of Theorem 8;
* :func:`nu` -- the single-trajectory second-moment bound :math:`\nu` of eq. (29) (Theorems 6 / 8);
* :func:`expected_horizon` -- :math:`\mathbb{E}[H]` of Lemmas 1-2, of the proof of Corollary 3,
  or the true expected number of state-action pairs an algorithm visits;
* :func:`smoothness_constant` -- :math:`L` of Lemma 3;
* :func:`corollary2_rhs`, :func:`admissible_step_range` -- eq. (20) and its step-size interval;
* :func:`corollary3_schedule`, :func:`sample_complexity` and the printed closed forms
  :func:`eq51_ugpomdp_samples`, :func:`eq52_qpgt_samples`, :func:`eq53_rpg_samples` -- Corollary 3;
* :func:`remark9_factor`, :func:`remark10_factor` -- Remarks 9 and 10;
* :func:`lemma7_eq57` ... :func:`lemma7_eq60` -- the series identities of Lemma 7.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = [
    "ESTIMATORS",
    "FIXED_HORIZON_ESTIMATORS",
    "HORIZON_CONVENTIONS",
    "NU_FORMS",
    "REMARK9_LIMIT",
    "REMARK10_LIMIT",
    "Corollary3Schedule",
    "f1",
    "f2",
    "f1_printed",
    "f2_printed",
    "nu",
    "nu_zhang_rpg",
    "expected_horizon",
    "smoothness_constant",
    "corollary2_rhs",
    "admissible_step_range",
    "corollary3_schedule",
    "sample_complexity",
    "eq51_ugpomdp_samples",
    "eq52_qpgt_samples",
    "eq53_rpg_samples",
    "remark9_factor",
    "remark10_factor",
    "lemma7_eq57",
    "lemma7_eq58",
    "lemma7_eq59",
    "lemma7_eq60",
]

#: Estimator names with a bound :math:`\nu` in eq. (29).
ESTIMATORS = ("ugpomdp", "qpgt", "alpha_ugpomdp", "alpha_qpgt", "rpg")
#: Fixed-horizon estimators (eqs. 6-8); only their trajectory length is known here.
FIXED_HORIZON_ESTIMATORS = ("gpomdp", "reinforce", "pgt")
#: Conventions accepted by :func:`expected_horizon`.
HORIZON_CONVENTIONS = ("lemma", "corollary3", "sampled")
#: Forms accepted by :func:`nu`.
NU_FORMS = ("printed", "unrelaxed")
#: :math:`\lim_{\gamma\to 1}` of the Remark 9 factor.
REMARK9_LIMIT = 3.0
#: :math:`\lim_{\gamma\to 1}` of the Remark 10 factor.
REMARK10_LIMIT = 4.0 / 3.0


# ----------------------------------------------------------------------------------------
# input validation and stable elementary pieces
# ----------------------------------------------------------------------------------------
def _out(value):
    """Return a NumPy float64 scalar for 0-d input, the array otherwise."""
    arr = np.asarray(value, dtype=np.float64)
    return arr[()] if arr.ndim == 0 else arr


def _float_array(value, name):
    try:
        arr = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a real number or array of real numbers; got {value!r}") from None
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be finite; got {value!r}")
    return arr


def _describe(arr, mask):
    bad = np.asarray(arr)[mask]
    return repr(float(bad.flat[0])) if bad.size else "?"


def _check_gamma(gamma, name="gamma"):
    g = _float_array(gamma, name)
    bad = (g < 0.0) | (g >= 1.0)
    if np.any(bad):
        raise ValueError(f"{name} must lie in [0, 1); got {_describe(g, bad)}")
    return g


def _check_alpha(alpha, name="alpha"):
    a = _float_array(alpha, name)
    bad = (a < 0.0) | (a >= 1.0)
    if np.any(bad):
        raise ValueError(f"{name} must lie in [0, 1); got {_describe(a, bad)}")
    return a


def _check_nonneg(value, name):
    v = _float_array(value, name)
    bad = v < 0.0
    if np.any(bad):
        raise ValueError(f"{name} must be non-negative; got {_describe(v, bad)}")
    return v


def _check_positive(value, name):
    v = _float_array(value, name)
    bad = v <= 0.0
    if np.any(bad):
        raise ValueError(f"{name} must be positive; got {_describe(v, bad)}")
    return v


def _check_x(x, g, name="x"):
    xa = _float_array(x, name)
    try:
        xb, gb = np.broadcast_arrays(xa, g)
    except ValueError:
        raise ValueError(f"{name} and gamma cannot be broadcast together: shapes {xa.shape}, {g.shape}") from None
    bad = (xb < gb) | (xb > 1.0)
    if np.any(bad):
        raise ValueError(f"{name} must lie in [gamma, 1] (x = gamma**alpha, alpha in [0, 1]); got {_describe(xb, bad)}")
    return xa


def _one_minus_pow(gamma, power):
    r"""Return :math:`1 - \gamma^{c}` for ``c = power >= 0`` without cancellation.

    Uses :math:`-\mathrm{expm1}(c \log\gamma)`; ``0**0 = 1`` (so the result is 0 when ``c = 0``)
    and ``0**c = 0`` for ``c > 0``.
    """
    g = np.asarray(gamma, dtype=np.float64)
    c = np.asarray(power, dtype=np.float64)
    with np.errstate(divide="ignore", invalid="ignore"):
        val = -np.expm1(c * np.log(g))
    return np.where(c == 0.0, 0.0, np.where(g == 0.0, 1.0, val))


def _pow(gamma, power):
    r""":math:`\gamma^{c}` for ``c >= 0`` with ``0**0 = 1``, computed without log-of-zero warnings."""
    g = np.asarray(gamma, dtype=np.float64)
    c = np.asarray(power, dtype=np.float64)
    with np.errstate(divide="ignore", invalid="ignore"):
        val = np.exp(c * np.log(g))
    return np.where(c == 0.0, 1.0, np.where(g == 0.0, 0.0, val))


def _one_minus_sqrt(g):
    r""":math:`1 - \sqrt\gamma = (1-\gamma)/(1+\sqrt\gamma)` (no cancellation)."""
    return (1.0 - g) / (1.0 + np.sqrt(g))


def _one_minus_g32(g):
    r""":math:`1 - \gamma\sqrt\gamma = (1-\gamma)(1+\sqrt\gamma+\gamma)/(1+\sqrt\gamma)`."""
    s = np.sqrt(g)
    return (1.0 - g) * (1.0 + s + g) / (1.0 + s)


def _f1_uv(u, v, g):
    r""":math:`f_1` in terms of ``u = 1 - gamma``, ``v = 1 - x`` (see :func:`f1`)."""
    w = u + g * v  # = 1 - gamma * x, a sum of non-negative terms
    return (u * (1.0 + 2.0 * g) + g * g * v) / (u * u * w * w)


def _f2_uv(u, v, g):
    r""":math:`f_2` in terms of ``u = 1 - gamma``, ``v = 1 - x`` (see :func:`f2`)."""
    return (1.0 + g) / (u * (u + g * v))


# ----------------------------------------------------------------------------------------
# eqs. (30), (31)
# ----------------------------------------------------------------------------------------
def f1(x, gamma):
    r"""The function :math:`f_1` of eq. (30), in its cancelled (stable) rational form.

    The printed eq. (30) is

    .. math::
        f_1(x) = \frac{(1-x)^2 - (1-x)(x-\gamma) - (x-\gamma)^2}{(1-\gamma)^2(1-x)^3}
               + \frac{x(x-\gamma)\big((1-x)+(1-\gamma x)\big)}{(1-x)^3(1-\gamma x)^2},

    whose two terms each diverge like :math:`(1-x)^{-3}` as :math:`x\to 1` while their sum stays
    bounded.  Bringing it to a common denominator and removing the common factor
    :math:`(1-x)^3` gives (exactly, for all :math:`x\in(\gamma,1)`)

    .. math::
        f_1(x) = \frac{1+\gamma-\gamma^2-\gamma^2 x}{(1-\gamma)^2(1-\gamma x)^2}
               = \frac{(1-\gamma)(1+2\gamma) + \gamma^2(1-x)}{(1-\gamma)^2\,(1-\gamma x)^2},

    and the last form, evaluated with :math:`1-\gamma x = (1-\gamma) + \gamma(1-x)`, is a ratio of
    sums of non-negative terms: it has no cancellation anywhere on :math:`x\in[\gamma,1]`.

    The formula extends continuously to the closed interval:

    * :math:`f_1(1) = \frac{1+2\gamma}{(1-\gamma)^3} = \frac{3}{(1-\gamma)^3}-\frac{2}{(1-\gamma)^2}`
      (``alpha = 0``).  This is the exact value of the last line of (33) before its final
      loosening, :math:`\tfrac12(1-\gamma)\sum_k\gamma^k(k+1)^2(k+2)` evaluated with the equality
      in (60); the printed UGPOMDP bound :math:`3/(1-\gamma)^3` drops the :math:`-2/(1-\gamma)^2`.
      So :math:`\lim_{\alpha\to0}\nu_{\alpha\text{-UGPOMDP}} = (1+2\gamma)/(1-\gamma)^3 <
      \nu_{\text{UGPOMDP}} = 3/(1-\gamma)^3`.
    * :math:`f_1(\gamma) = \frac{1}{(1-\gamma)^3}` (``alpha = 1``).

    :math:`f_1` is increasing in :math:`x` on :math:`[\gamma, 1]`, so :math:`f_1(\gamma^\alpha)`
    decreases in :math:`\alpha` (the observation on Fig. 1).

    Parameters
    ----------
    x : float or array_like
        Argument, :math:`x = \gamma^\alpha \in [\gamma, 1]`.
    gamma : float or array_like
        Discount factor in [0, 1).

    Returns
    -------
    float or ndarray
        :math:`f_1(x)`, broadcast over ``x`` and ``gamma``.

    Raises
    ------
    ValueError
        If ``gamma`` is outside [0, 1) or ``x`` outside [gamma, 1].
    """
    g = _check_gamma(gamma)
    xa = _check_x(x, g)
    return _out(_f1_uv(1.0 - g, 1.0 - xa, g))


def f2(x, gamma):
    r"""The function :math:`f_2` of eq. (31), in its cancelled (stable) rational form.

    The printed eq. (31) is

    .. math::
        f_2(x) = \frac{(1-\gamma) - 2(x-\gamma)}{(1-\gamma)(1-x)^2}
               + \frac{x(x-\gamma)}{(1-x)^2(1-\gamma x)},

    whose terms diverge like :math:`(1-x)^{-2}` as :math:`x\to1`.  The common factor
    :math:`(1-x)^2` cancels exactly and leaves

    .. math::
        f_2(x) = \frac{1+\gamma}{(1-\gamma)(1-\gamma x)},
        \qquad 1-\gamma x = (1-\gamma)+\gamma(1-x),

    which is cancellation-free on :math:`x\in[\gamma,1]` and extends it continuously:

    * :math:`f_2(1) = \frac{1+\gamma}{(1-\gamma)^2} = \frac{2}{(1-\gamma)^2}-\frac{1}{1-\gamma}`
      (``alpha = 0``), the exact value of :math:`(1-\gamma)\sum_k\gamma^k(k+1)^2` in (37)
      before its loosening by (59) to :math:`2/(1-\gamma)^2`;
    * :math:`f_2(\gamma) = \frac{1}{(1-\gamma)^2}` (``alpha = 1``);
    * :math:`f_2(\sqrt\gamma) = \frac{1+\gamma}{(1-\gamma)(1-\gamma\sqrt\gamma)}` (Part V of the
      proof of Theorem 8).

    Parameters
    ----------
    x : float or array_like
        Argument, :math:`x = \gamma^\alpha \in [\gamma, 1]`.
    gamma : float or array_like
        Discount factor in [0, 1).

    Returns
    -------
    float or ndarray
        :math:`f_2(x)`.

    Raises
    ------
    ValueError
        If ``gamma`` is outside [0, 1) or ``x`` outside [gamma, 1].
    """
    g = _check_gamma(gamma)
    xa = _check_x(x, g)
    return _out(_f2_uv(1.0 - g, 1.0 - xa, g))


def f1_printed(x, gamma):
    r"""Eq. (30) exactly as printed (reference only; loses accuracy as :math:`x\to1`).

    .. math::
        f_1(x) = \frac{(1-x)^2 - (1-x)(x-\gamma) - (x-\gamma)^2}{(1-\gamma)^2(1-x)^3}
               + \frac{x(x-\gamma)\big((1-x)+(1-\gamma x)\big)}{(1-x)^3(1-\gamma x)^2}

    Parameters
    ----------
    x : float or array_like
        Argument in [gamma, 1) (the printed form is undefined at ``x = 1``).
    gamma : float or array_like
        Discount factor in [0, 1).

    Returns
    -------
    float or ndarray
    """
    g = _check_gamma(gamma)
    xa = _check_x(x, g)
    if np.any(xa == 1.0):
        raise ValueError("x must be < 1 in the printed form of eq. (30) (0/0 at x = 1); use f1")
    t1 = ((1 - xa) ** 2 - (1 - xa) * (xa - g) - (xa - g) ** 2) / ((1 - g) ** 2 * (1 - xa) ** 3)
    t2 = xa * (xa - g) * ((1 - xa) + (1 - g * xa)) / ((1 - xa) ** 3 * (1 - g * xa) ** 2)
    return _out(t1 + t2)


def f2_printed(x, gamma):
    r"""Eq. (31) exactly as printed (reference only; loses accuracy as :math:`x\to1`).

    .. math::
        f_2(x) = \frac{(1-\gamma) - 2(x-\gamma)}{(1-\gamma)(1-x)^2}
               + \frac{x(x-\gamma)}{(1-x)^2(1-\gamma x)}

    Parameters
    ----------
    x : float or array_like
        Argument in [gamma, 1) (the printed form is undefined at ``x = 1``).
    gamma : float or array_like
        Discount factor in [0, 1).

    Returns
    -------
    float or ndarray
    """
    g = _check_gamma(gamma)
    xa = _check_x(x, g)
    if np.any(xa == 1.0):
        raise ValueError("x must be < 1 in the printed form of eq. (31) (0/0 at x = 1); use f2")
    t1 = ((1 - g) - 2 * (xa - g)) / ((1 - g) * (1 - xa) ** 2)
    t2 = xa * (xa - g) / ((1 - xa) ** 2 * (1 - g * xa))
    return _out(t1 + t2)


# ----------------------------------------------------------------------------------------
# eq. (29): nu
# ----------------------------------------------------------------------------------------
def _check_estimator(estimator, allowed):
    if not isinstance(estimator, str) or estimator not in allowed:
        raise ValueError(f"estimator must be one of {', '.join(allowed)}; got {estimator!r}")
    return estimator


def _resolve_alpha(estimator, alpha):
    """Return the alpha array an estimator uses (validating the alpha the caller passed)."""
    if estimator in ("ugpomdp", "qpgt"):
        if alpha is not None:
            a = _check_alpha(alpha)
            if np.any(a != 0.0):
                raise ValueError(f"alpha must be 0 or None for {estimator!r}; use 'alpha_{estimator}' "
                                 f"for alpha > 0")
            return a
        return np.float64(0.0)
    if estimator == "rpg":
        if alpha is not None:
            a = _float_array(alpha, "alpha")
            if np.any(a != 0.5):
                raise ValueError("alpha must be 0.5 or None for 'rpg' (RPG is alpha_qpgt with alpha = 1/2)")
            return a
        return np.float64(0.5)
    if alpha is None:
        raise ValueError(f"alpha is required for {estimator!r}")
    return _check_alpha(alpha)


def nu(estimator, gamma, alpha=None, G2=1.0, r_max=1.0, form="printed"):
    r"""Bound :math:`\nu \ge \mathbb{E}\|g(\tau\mid\theta)\|^2` of one trajectory, eq. (29) (Thm. 6 / 8).

    ``form="printed"`` returns eq. (29) as printed:

    =================  =====================================================================
    ``ugpomdp``        :math:`3G^2r_{\max}^2/(1-\gamma)^3`  (eq. 33)
    ``qpgt``           :math:`2G^2r_{\max}^2/(1-\gamma)^4`  (eq. 38)
    ``alpha_ugpomdp``  :math:`G^2r_{\max}^2 f_1(\gamma^\alpha)` (Part III)
    ``alpha_qpgt``     :math:`G^2r_{\max}^2 f_2(\gamma^\alpha)/(1-\gamma)^2
                       = \frac{(1+\gamma)G^2r_{\max}^2}{(1-\gamma)^3(1-\gamma^{1+\alpha})}` (eq. 44)
    ``rpg``            :math:`2G^2r_{\max}^2/\big((1-\gamma)^3(1-\gamma\sqrt\gamma)\big)` (Part V)
    =================  =====================================================================

    ``form="unrelaxed"`` returns, for ``ugpomdp``, ``qpgt`` and ``rpg``, the exact value of the
    last series of the respective proof before its final loosening: :math:`(1+2\gamma)/(1-\gamma)^3`
    (instead of :math:`3/(1-\gamma)^3`), :math:`(1+\gamma)/(1-\gamma)^4` (instead of
    :math:`2/(1-\gamma)^4`) and :math:`(1+\gamma)/((1-\gamma)^3(1-\gamma\sqrt\gamma))` (instead of
    :math:`2/(\cdot)`), all times :math:`G^2r_{\max}^2`.  The ``alpha_*`` bounds are already
    unrelaxed, so both forms agree for them.

    Notes
    -----
    * ``alpha_*`` at ``alpha = 0``: the value returned is the continuous extension,
      :math:`f_1(1) = (1+2\gamma)/(1-\gamma)^3` and :math:`f_2(1)/(1-\gamma)^2 =
      (1+\gamma)/(1-\gamma)^4`.  These differ from the printed UGPOMDP / Q-PGT values
      :math:`3/(1-\gamma)^3` and :math:`2/(1-\gamma)^4` (a finding: eq. (29) is not continuous at
      ``alpha = 0``; the printed ``alpha = 0`` cases carry the extra loosening
      :math:`1+2\gamma\le3`, :math:`1+\gamma\le2`).  They coincide with ``form="unrelaxed"``.
    * RPG: eq. (29) lists RPG as ``alpha_qpgt`` with ``alpha = 1/2`` but prints
      :math:`2/((1-\gamma)^3(1-\gamma\sqrt\gamma))`, whereas :math:`f_2(\sqrt\gamma)/(1-\gamma)^2 =
      (1+\gamma)/((1-\gamma)^3(1-\gamma\sqrt\gamma))`; the printed value is larger by
      :math:`2/(1+\gamma)` (equal only in the limit :math:`\gamma\to1`).
    * ``alpha`` must be ``None`` or 0 for ``ugpomdp``/``qpgt``, ``None`` or 0.5 for ``rpg``, and
      is required for ``alpha_*``.

    Parameters
    ----------
    estimator : {"ugpomdp", "qpgt", "alpha_ugpomdp", "alpha_qpgt", "rpg"}
    gamma : float or array_like
        Discount factor in [0, 1).
    alpha : float or array_like, optional
        Hyper-parameter in [0, 1) of the ``alpha_*`` estimators.
    G2 : float or array_like, default 1.0
        :math:`G^2` of Assumption 5 (non-negative).
    r_max : float or array_like, default 1.0
        Reward bound (non-negative).
    form : {"printed", "unrelaxed"}, default "printed"

    Returns
    -------
    float or ndarray
        :math:`\nu`, broadcast over ``gamma``, ``alpha``, ``G2``, ``r_max``.

    Raises
    ------
    ValueError
        Unknown estimator or form, or an argument outside its domain.
    """
    _check_estimator(estimator, ESTIMATORS)
    if form not in NU_FORMS:
        raise ValueError(f"form must be one of {', '.join(NU_FORMS)}; got {form!r}")
    g = _check_gamma(gamma)
    a = _resolve_alpha(estimator, alpha)
    scale = _check_nonneg(G2, "G2") * _check_nonneg(r_max, "r_max") ** 2
    u = 1.0 - g
    unrelaxed = form == "unrelaxed"
    if estimator == "ugpomdp":
        core = ((1.0 + 2.0 * g) if unrelaxed else 3.0) / u**3
    elif estimator == "qpgt":
        core = ((1.0 + g) if unrelaxed else 2.0) / u**4
    elif estimator == "rpg":
        core = ((1.0 + g) if unrelaxed else 2.0) / (u**3 * _one_minus_g32(g))
    elif estimator == "alpha_ugpomdp":
        core = _f1_uv(u, _one_minus_pow(g, a), g)
    else:  # alpha_qpgt
        core = _f2_uv(u, _one_minus_pow(g, a), g) / u**2
    core = core + np.zeros_like(a)  # broadcast against alpha also when alpha is fixed (0 or 1/2)
    return _out(scale * core)


def nu_zhang_rpg(gamma, G2=1.0, r_max=1.0):
    r"""The RPG bound of [61, Theorem 3.4] quoted in Remark 9.

    .. math:: \nu_{[61]} = \frac{G^2 r_{\max}^2}{(1-\gamma)^2(1-\sqrt\gamma)^2}

    Parameters
    ----------
    gamma : float or array_like
    G2, r_max : float or array_like

    Returns
    -------
    float or ndarray
    """
    g = _check_gamma(gamma)
    scale = _check_nonneg(G2, "G2") * _check_nonneg(r_max, "r_max") ** 2
    return _out(scale / ((1.0 - g) ** 2 * _one_minus_sqrt(g) ** 2))


# ----------------------------------------------------------------------------------------
# Lemmas 1-2 and the proof of Corollary 3: expected horizon
# ----------------------------------------------------------------------------------------
def expected_horizon(estimator, gamma, alpha=None, convention="lemma", horizon=None):
    r"""Expected trajectory length :math:`\mathbb{E}[H]` under one of three conventions.

    With :math:`p = \gamma^{1-\alpha}` (:math:`p=\gamma` for UGPOMDP / Q-PGT,
    :math:`p=\sqrt\gamma` for RPG):

    ``"lemma"`` (Lemmas 1-2)
        :math:`1/(1-p)` for every estimator; Q-PGT gets :math:`1/(1-\gamma)` as the text after
        Corollary 3 says ("the expected horizon for Q-PGT is :math:`1/(1-\gamma)` (Lemma 1)").
    ``"corollary3"`` (proof of Corollary 3, text after eq. 50)
        UGPOMDP :math:`1/(1-\gamma)`; Q-PGT :math:`2/(1-\gamma)` ("H = H_1 + H_2 with
        :math:`\mathbb{E}[H_1]=\mathbb{E}[H_2]=1/(1-\gamma)`"); RPG :math:`2/(1-\sqrt\gamma)`
        (":math:`\mathbb{E}[H_1]=\mathbb{E}[H_2]=1/(1-\sqrt\gamma)`").  Extended the same way:
        ``alpha_ugpomdp`` has one horizon, :math:`1/(1-p)`; ``alpha_qpgt`` has two horizons,
        each taken as :math:`1/(1-p)`, giving :math:`2/(1-p)` (this reproduces both the Q-PGT and
        the RPG values).  Note that in Algorithm 7 :math:`H_1-1\sim\mathrm{Geom}(1-\gamma)`, so
        :math:`\mathbb{E}[H_1] = 1/(1-\gamma)`, not :math:`1/(1-\sqrt\gamma)`: the text's RPG value
        does not describe Algorithm 7.
    ``"sampled"``
        The true expected number of state-action pairs the algorithm as printed visits (= actions
        taken = rewards observed).  Algorithms 2/3/6 visit :math:`s_0,\dots,s_{H-1}`:
        :math:`\mathbb{E}[H] = 1/(1-p)`.  Algorithms 4/7 visit :math:`s_0,\dots,s_{H_1+H_2-2}`:
        :math:`\mathbb{E}[H_1+H_2-1] = \frac{1}{1-\gamma} + \frac{1}{1-p} - 1`.
        The fixed-horizon estimators ``gpomdp``, ``reinforce``, ``pgt`` need ``horizon`` and
        return it (for any convention: a fixed horizon has no ambiguity).

    All forms are evaluated without cancellation: :math:`1-p = -\mathrm{expm1}((1-\alpha)\log\gamma)`
    and :math:`\frac{1}{1-\gamma}+\frac{1}{1-p}-1 = \frac{1}{1-\gamma}+\frac{p}{1-p}`.

    Parameters
    ----------
    estimator : str
        One of :data:`ESTIMATORS` or :data:`FIXED_HORIZON_ESTIMATORS`.
    gamma : float or array_like
        Discount factor in [0, 1).
    alpha : float or array_like, optional
        As in :func:`nu`.
    convention : {"lemma", "corollary3", "sampled"}, default "lemma"
    horizon : int or array_like of int, optional
        Fixed horizon :math:`H \ge 1`, required for (and only for) the fixed-horizon estimators.

    Returns
    -------
    float or ndarray
        :math:`\mathbb{E}[H]`.

    Raises
    ------
    ValueError
        Unknown estimator or convention, or an argument outside its domain.
    """
    _check_estimator(estimator, ESTIMATORS + FIXED_HORIZON_ESTIMATORS)
    if convention not in HORIZON_CONVENTIONS:
        raise ValueError(f"convention must be one of {', '.join(HORIZON_CONVENTIONS)}; got {convention!r}")
    g = _check_gamma(gamma)
    if estimator in FIXED_HORIZON_ESTIMATORS:
        if horizon is None:
            raise ValueError(f"horizon is required for the fixed-horizon estimator {estimator!r}")
        h = _float_array(horizon, "horizon")
        if np.any((h < 1) | (h != np.round(h))):
            raise ValueError(f"horizon must be a positive integer; got {horizon!r}")
        if alpha is not None:
            raise ValueError(f"alpha is not a parameter of {estimator!r}")
        return _out(np.broadcast_to(h, np.broadcast(h, g).shape).copy())
    if horizon is not None:
        raise ValueError(f"horizon is not a parameter of {estimator!r} (its horizon is random)")
    a = _resolve_alpha(estimator, alpha)
    one_minus_p = _one_minus_pow(g, 1.0 - a)  # 1 - gamma^(1-alpha) > 0 since alpha < 1
    inv = 1.0 / one_minus_p
    two_horizons = estimator in ("qpgt", "alpha_qpgt", "rpg")
    if convention == "lemma" or not two_horizons:
        return _out(inv)
    if convention == "corollary3":
        return _out(2.0 * inv)
    # sampled, Algorithms 4 / 7: 1/(1-gamma) + p/(1-p)
    return _out(1.0 / (1.0 - g) + _pow(g, 1.0 - a) * inv)


# ----------------------------------------------------------------------------------------
# Lemma 3, Corollary 2
# ----------------------------------------------------------------------------------------
def smoothness_constant(gamma, G2, F, r_max):
    r"""Smoothness constant :math:`L` of Lemma 3 (Lemma 4.4 in [58]).

    .. math:: L = \frac{r_{\max}}{(1-\gamma)^2}\,(G^2 + F)

    Parameters
    ----------
    gamma : float or array_like
        Discount factor in [0, 1).
    G2, F : float or array_like
        Constants :math:`G^2`, :math:`F` of Assumption 5 (non-negative).
    r_max : float or array_like
        Reward bound (non-negative).

    Returns
    -------
    float or ndarray
    """
    g = _check_gamma(gamma)
    G2a = _check_nonneg(G2, "G2")
    Fa = _check_nonneg(F, "F")
    ra = _check_nonneg(r_max, "r_max")
    return _out(ra * (G2a + Fa) / (1.0 - g) ** 2)


def _check_batch(m):
    ma = _float_array(m, "m")
    if np.any(ma < 1.0):
        raise ValueError(f"m (batch size) must be >= 1; got {m!r}")
    return ma


def admissible_step_range(L, m, which="corollary2"):
    r"""Open step-size interval of Corollary 2, or the narrower one used in the proof of Corollary 3.

    .. math::
        \eta \in \Big(0, \frac{2}{L(1-1/m)}\Big) \;(\text{Corollary 2}),\qquad
        \eta \in \Big(0, \frac{1}{L(1-1/m)}\Big) \;(\text{proof of Corollary 3}).

    For ``m = 1`` the upper end is ``inf`` (B = 0 in Proposition 1).

    Parameters
    ----------
    L : float or array_like
        Smoothness constant (positive).
    m : float or array_like
        Batch size, ``m >= 1``.
    which : {"corollary2", "corollary3"}

    Returns
    -------
    tuple of (float or ndarray, float or ndarray)
        ``(low, high)`` with ``low = 0``; both ends are excluded.
    """
    if which not in ("corollary2", "corollary3"):
        raise ValueError(f"which must be 'corollary2' or 'corollary3'; got {which!r}")
    La = _check_positive(L, "L")
    ma = _check_batch(m)
    B = 1.0 - 1.0 / ma
    num = 2.0 if which == "corollary2" else 1.0
    with np.errstate(divide="ignore"):
        high = np.where(B == 0.0, np.inf, num / (La * np.where(B == 0.0, 1.0, B)))
    return _out(np.zeros_like(high)), _out(high)


def corollary2_rhs(J_gap, eta, K, m, L, nu):
    r"""Right-hand side of eq. (20) (Corollary 2), the bound on :math:`\mathbb{E}\|\nabla J(\theta_U)\|^2`.

    .. math::
        \frac{2(J^\star-J^{(0)})}{\eta K\,(2 - L\eta(1-1/m))}
        + \frac{L\nu\eta}{m\,(2 - L\eta(1-1/m))}

    Parameters
    ----------
    J_gap : float or array_like
        :math:`J^\star - J^{(0)} \ge 0`.
    eta : float or array_like
        Step size in the open interval of :func:`admissible_step_range`.
    K : float or array_like
        Number of iterations (positive).
    m : float or array_like
        Batch size, ``m >= 1``.
    L : float or array_like
        Smoothness constant (Lemma 3).
    nu : float or array_like
        Second-moment bound (eq. 29).

    Returns
    -------
    float or ndarray

    Raises
    ------
    ValueError
        If ``eta`` is outside the interval of Corollary 2 (the bound does not apply).
    """
    Ja = _check_nonneg(J_gap, "J_gap")
    ea = _check_positive(eta, "eta")
    Ka = _check_positive(K, "K")
    ma = _check_batch(m)
    La = _check_positive(L, "L")
    na = _check_nonneg(nu, "nu")
    denom = 2.0 - La * ea * (1.0 - 1.0 / ma)
    if np.any(denom <= 0.0):
        raise ValueError("eta must lie in (0, 2/(L(1-1/m))) for eq. (20) to hold")
    return _out(2.0 * Ja / (ea * Ka * denom) + La * na * ea / (ma * denom))


# ----------------------------------------------------------------------------------------
# Corollary 3, eqs. (45)-(53)
# ----------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Corollary3Schedule:
    r"""Parameter choice of Corollary 3 (eqs. 45-50).

    Attributes
    ----------
    eps : float or ndarray
        Target accuracy :math:`\epsilon`.
    m : float or ndarray
        Batch size, in ``[batch_min, batch_max]``.
    eta : float or ndarray
        Step size :math:`\eta = \epsilon^2 m/(2L\nu)` (eq. 46 with equality).
    batch_min, batch_max : float or ndarray
        Admissible batch sizes :math:`[1, 2\nu/\epsilon^2]`.
    K : float or ndarray
        Iterations :math:`K = 8(J^\star-J^{(0)})L\nu/(m\epsilon^4)` (eq. 49 with equality; real).
    iterations : float or ndarray
        :math:`\lceil K\rceil`, the smallest integer number of iterations.
    expected_horizon : float or ndarray
        :math:`\mathbb{E}[H]` used in eq. (50).
    total_samples : float or ndarray
        :math:`K m\,\mathbb{E}[H] = 8L\nu(J^\star-J^{(0)})\mathbb{E}[H]/\epsilon^4` (eq. 50).
    """

    eps: object
    m: object
    eta: object
    batch_min: object
    batch_max: object
    K: object
    iterations: object
    expected_horizon: object
    total_samples: object


def corollary3_schedule(eps, m, L, nu, J_gap, expected_horizon):
    r"""Step size, batch range, iteration count and total samples of Corollary 3 (eqs. 45-50).

    .. math::
        \eta = \frac{\epsilon^2 m}{2L\nu},\quad 1\le m\le\frac{2\nu}{\epsilon^2},\quad
        K = \frac{8(J^\star-J^{(0)})L\nu}{m\epsilon^4},\quad
        Km\,\mathbb{E}[H] = \frac{8L\nu(J^\star-J^{(0)})\mathbb{E}[H]}{\epsilon^4}.

    With these choices each term of (45) equals :math:`\epsilon^2/2`, and :math:`m\le2\nu/\epsilon^2`
    implies :math:`\eta \le 1/(L(1-1/m))` (proof of Corollary 3), so eq. (20) is at most
    :math:`\epsilon^2`.

    Parameters
    ----------
    eps : float or array_like
        Target accuracy (positive).
    m : float or array_like
        Batch size in :math:`[1, 2\nu/\epsilon^2]`.
    L : float or array_like
        Smoothness constant (positive).
    nu : float or array_like
        Second-moment bound (positive).
    J_gap : float or array_like
        :math:`J^\star - J^{(0)} \ge 0`.
    expected_horizon : float or array_like
        :math:`\mathbb{E}[H] \ge 1` (see :func:`expected_horizon`; the parameter shadows it here).

    Returns
    -------
    Corollary3Schedule

    Raises
    ------
    ValueError
        If ``m`` is outside :math:`[1, 2\nu/\epsilon^2]` or another argument is out of domain.
    """
    ea = _check_positive(eps, "eps")
    ma = _check_batch(m)
    La = _check_positive(L, "L")
    na = _check_positive(nu, "nu")
    Ja = _check_nonneg(J_gap, "J_gap")
    Ha = _float_array(expected_horizon, "expected_horizon")
    if np.any(Ha < 1.0):
        raise ValueError(f"expected_horizon must be >= 1; got {expected_horizon!r}")
    batch_max = 2.0 * na / ea**2
    if np.any(ma > batch_max):
        raise ValueError("m must satisfy 1 <= m <= 2 nu / eps**2 (Corollary 3)")
    eta = ea**2 * ma / (2.0 * La * na)
    K = 8.0 * Ja * La * na / (ma * ea**4)
    total = K * ma * Ha
    return Corollary3Schedule(
        eps=_out(ea), m=_out(ma), eta=_out(eta), batch_min=_out(np.ones_like(batch_max)),
        batch_max=_out(batch_max), K=_out(K), iterations=_out(np.ceil(K)),
        expected_horizon=_out(Ha), total_samples=_out(total),
    )


def sample_complexity(estimator, J_gap, G2, F, r_max, gamma, eps, alpha=None,
                      eh_convention="lemma", form="printed"):
    r"""Total expected samples of eq. (50), recomputed from :math:`L`, :math:`\nu` and :math:`\mathbb{E}[H]`.

    .. math:: K m\,\mathbb{E}[H] = \frac{8 L \nu (J^\star - J^{(0)})\,\mathbb{E}[H]}{\epsilon^4}

    with :math:`L` from :func:`smoothness_constant`, :math:`\nu` from :func:`nu` (``form``) and
    :math:`\mathbb{E}[H]` from :func:`expected_horizon` (``eh_convention``).  With the default
    ``"lemma"`` convention this reproduces the printed closed forms (51), (52), (53) exactly; with
    ``"corollary3"`` (the convention the text right before (51) states) Q-PGT and RPG come out
    twice as large as printed.

    Parameters
    ----------
    estimator : str
        One of :data:`ESTIMATORS`.
    J_gap, G2, F, r_max, gamma, eps : float or array_like
    alpha : float or array_like, optional
    eh_convention : {"lemma", "corollary3", "sampled"}
    form : {"printed", "unrelaxed"}

    Returns
    -------
    float or ndarray
    """
    Ja = _check_nonneg(J_gap, "J_gap")
    ea = _check_positive(eps, "eps")
    L = smoothness_constant(gamma, G2, F, r_max)
    n = nu(estimator, gamma, alpha=alpha, G2=G2, r_max=r_max, form=form)
    H = expected_horizon(estimator, gamma, alpha=alpha, convention=eh_convention)
    return _out(8.0 * L * n * Ja * H / ea**4)


def _closed_form_common(J_gap, G2, F, r_max, gamma, eps):
    Ja = _check_nonneg(J_gap, "J_gap")
    G2a = _check_nonneg(G2, "G2")
    Fa = _check_nonneg(F, "F")
    ra = _check_nonneg(r_max, "r_max")
    g = _check_gamma(gamma)
    ea = _check_positive(eps, "eps")
    return Ja * G2a * ra**3 * (G2a + Fa) / ea**4, g


def eq51_ugpomdp_samples(J_gap, G2, F, r_max, gamma, eps):
    r"""Printed sample complexity of UGPOMDP, eq. (51).

    .. math:: \frac{24(J^\star-J^{(0)})G^2r_{\max}^3(G^2+F)}{(1-\gamma)^6\epsilon^4}

    Parameters
    ----------
    J_gap, G2, F, r_max, gamma, eps : float or array_like

    Returns
    -------
    float or ndarray
    """
    c, g = _closed_form_common(J_gap, G2, F, r_max, gamma, eps)
    return _out(24.0 * c / (1.0 - g) ** 6)


def eq52_qpgt_samples(J_gap, G2, F, r_max, gamma, eps):
    r"""Printed sample complexity of Q-PGT, eq. (52).

    .. math:: \frac{16(J^\star-J^{(0)})G^2r_{\max}^3(G^2+F)}{(1-\gamma)^7\epsilon^4}

    It equals :math:`8L\nu(J^\star-J^{(0)})\mathbb{E}[H]/\epsilon^4` with
    :math:`\mathbb{E}[H] = 1/(1-\gamma)` (Lemma 1), not with the :math:`2/(1-\gamma)` stated in the
    proof just before it.

    Parameters
    ----------
    J_gap, G2, F, r_max, gamma, eps : float or array_like

    Returns
    -------
    float or ndarray
    """
    c, g = _closed_form_common(J_gap, G2, F, r_max, gamma, eps)
    return _out(16.0 * c / (1.0 - g) ** 7)


def eq53_rpg_samples(J_gap, G2, F, r_max, gamma, eps):
    r"""Printed sample complexity of RPG (alpha-QPGT, alpha = 1/2), eq. (53).

    .. math::
        \frac{16(J^\star-J^{(0)})G^2r_{\max}^3(G^2+F)}{(1-\gamma)^5(1-\sqrt\gamma)(1-\gamma\sqrt\gamma)\epsilon^4}

    It equals eq. (50) with :math:`\mathbb{E}[H] = 1/(1-\sqrt\gamma)` (Lemma 2), not with the
    :math:`2/(1-\sqrt\gamma)` stated in the proof just before it.

    Parameters
    ----------
    J_gap, G2, F, r_max, gamma, eps : float or array_like

    Returns
    -------
    float or ndarray
    """
    c, g = _closed_form_common(J_gap, G2, F, r_max, gamma, eps)
    return _out(16.0 * c / ((1.0 - g) ** 5 * _one_minus_sqrt(g) * _one_minus_g32(g)))


# ----------------------------------------------------------------------------------------
# Remarks 9 and 10
# ----------------------------------------------------------------------------------------
def remark9_factor(gamma, form="printed"):
    r"""Improvement factor of the RPG bound :math:`\nu` over [61, Theorem 3.4] (Remark 9).

    .. math::
        \frac{G^2r_{\max}^2}{(1-\gamma)^2(1-\sqrt\gamma)^2}\Big/
        \frac{2G^2r_{\max}^2}{(1-\gamma)^3(1-\gamma\sqrt\gamma)}
        = \frac{(1-\gamma)(1-\gamma\sqrt\gamma)}{2(1-\sqrt\gamma)^2}
        = \frac{1+2\gamma+2\sqrt\gamma+\gamma\sqrt\gamma}{2}
        \xrightarrow[\gamma\to1]{} 3 .

    Parameters
    ----------
    gamma : float or array_like
        Discount factor in [0, 1).
    form : {"printed", "ratio"}
        ``"printed"``: the final printed form; ``"ratio"``: the defining ratio
        :func:`nu_zhang_rpg` / :func:`nu` ``("rpg")``.

    Returns
    -------
    float or ndarray
    """
    g = _check_gamma(gamma)
    if form == "printed":
        s = np.sqrt(g)
        return _out((1.0 + 2.0 * g + 2.0 * s + g * s) / 2.0)
    if form == "ratio":
        return _out(nu_zhang_rpg(g) / nu("rpg", g))
    raise ValueError(f"form must be 'printed' or 'ratio'; got {form!r}")


def remark10_factor(gamma, form="printed"):
    r"""Sample-complexity ratio RPG / Q-PGT, eq. (53) / eq. (52) (Remark 10).

    .. math::
        \frac{(1-\gamma)^2}{(1-\sqrt\gamma)(1-\gamma\sqrt\gamma)}
        = \frac{(1+\sqrt\gamma)^2}{1+\sqrt\gamma+\gamma}
        = 1 + \frac{\sqrt\gamma}{1+\sqrt\gamma+\gamma}
        \xrightarrow[\gamma\to1]{} \frac43 .

    Parameters
    ----------
    gamma : float or array_like
        Discount factor in [0, 1).
    form : {"printed", "ratio"}
        ``"printed"``: :math:`1+\sqrt\gamma/(1+\sqrt\gamma+\gamma)`; ``"ratio"``:
        :func:`eq53_rpg_samples` / :func:`eq52_qpgt_samples` (common factors set to 1).

    Returns
    -------
    float or ndarray
    """
    g = _check_gamma(gamma)
    if form == "printed":
        s = np.sqrt(g)
        return _out(1.0 + s / (1.0 + s + g))
    if form == "ratio":
        return _out(eq53_rpg_samples(1.0, 1.0, 0.0, 1.0, g, 1.0) / eq52_qpgt_samples(1.0, 1.0, 0.0, 1.0, g, 1.0))
    raise ValueError(f"form must be 'printed' or 'ratio'; got {form!r}")


# ----------------------------------------------------------------------------------------
# Lemma 7
# ----------------------------------------------------------------------------------------
def lemma7_eq57(gamma, K):
    r"""Finite sum of eq. (57): :math:`\sum_{k=0}^{K}(k+1)\gamma^k`.

    .. math:: \frac{1-\gamma^{K+1}}{(1-\gamma)^2} - \frac{(K+1)\gamma^{K+1}}{1-\gamma}

    Parameters
    ----------
    gamma : float or array_like
        In [0, 1).
    K : int or array_like of int
        Non-negative upper index.

    Returns
    -------
    float or ndarray
    """
    g = _check_gamma(gamma)
    Ka = _float_array(K, "K")
    if np.any((Ka < 0) | (Ka != np.round(Ka))):
        raise ValueError(f"K must be a non-negative integer; got {K!r}")
    gk1 = _pow(g, Ka + 1.0)
    one_minus = _one_minus_pow(g, Ka + 1.0)
    return _out(one_minus / (1.0 - g) ** 2 - (Ka + 1.0) * gk1 / (1.0 - g))


def lemma7_eq58(gamma):
    r"""Eq. (58): :math:`\sum_{k\ge0}(k+1)\gamma^k = 1/(1-\gamma)^2`.

    Parameters
    ----------
    gamma : float or array_like

    Returns
    -------
    float or ndarray
    """
    g = _check_gamma(gamma)
    return _out(1.0 / (1.0 - g) ** 2)


def lemma7_eq59(gamma):
    r"""Eq. (59) (the equality): :math:`\sum_{k\ge0}(k+1)^2\gamma^k = \frac{1+\gamma}{(1-\gamma)^3}`.

    .. math:: \frac{2}{(1-\gamma)^3} - \frac{1}{(1-\gamma)^2} = \frac{1+\gamma}{(1-\gamma)^3}

    Parameters
    ----------
    gamma : float or array_like

    Returns
    -------
    float or ndarray
    """
    g = _check_gamma(gamma)
    return _out((1.0 + g) / (1.0 - g) ** 3)


def lemma7_eq60(gamma):
    r"""Eq. (60) (the equality): :math:`\sum_{k\ge0}(k+1)^2(k+2)\gamma^k = \frac{2(1+2\gamma)}{(1-\gamma)^4}`.

    .. math:: \frac{6}{(1-\gamma)^4} - \frac{4}{(1-\gamma)^3} = \frac{2(1+2\gamma)}{(1-\gamma)^4}

    Parameters
    ----------
    gamma : float or array_like

    Returns
    -------
    float or ndarray
    """
    g = _check_gamma(gamma)
    return _out(2.0 * (1.0 + 2.0 * g) / (1.0 - g) ** 4)
