"""Tests of the exact-data figures (tightness, bias, mc_convergence, mse_budget).

Expectations are recomputed independently of :mod:`figures.exact_figures`: exact moments are
taken from :mod:`upg_theory.exact_moments` directly (not through the estimator registry the
figures use), the bounds of eq. (29) are transcribed again from the printed eqs. (30), (31),
G^2 of Assumption 5 is recomputed by an explicit sum over actions, GPOMDP's mean for short
horizons is obtained by enumerating every trajectory, and expected lengths come from Lemmas 1-2.
"""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest

from figures import exact_figures as ef
from figures import output
from tabular_mdps import FiniteMDP, SoftmaxPolicy, policy_gradient, random_mdp
from upg_theory import exact_moments as em

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"
PDF_MAGIC = b"%PDF"


# ----------------------------------------------------------------------------------------
# independent transcriptions
# ----------------------------------------------------------------------------------------
def printed_f1(x, g):
    """Eq. (30) as printed (valid for gamma <= x < 1)."""
    return (((1 - x) ** 2 - (1 - x) * (x - g) - (x - g) ** 2) / ((1 - g) ** 2 * (1 - x) ** 3)
            + x * (x - g) * ((1 - x) + (1 - g * x)) / ((1 - x) ** 3 * (1 - g * x) ** 2))


def printed_f2(x, g):
    """Eq. (31) as printed (valid for gamma <= x < 1)."""
    return ((1 - g) - 2 * (x - g)) / ((1 - g) * (1 - x) ** 2) + x * (x - g) / ((1 - x) ** 2 * (1 - g * x))


def g2_by_sum(pol):
    """G^2 of Assumption 5: max_s sum_a pi(a|s) ||grad log pi(a|s)||^2 from the dense scores."""
    scores = pol.scores  # (S, A, d)
    per_state = np.einsum("sa,sa->s", pol.probs, np.sum(scores**2, axis=-1))
    return float(per_state.max())


def brute_force_gpomdp_mean(mdp, pol, H):
    """E[g_GPOMDP(H)] (eq. 7) by enumerating all (S*A)^H state-action sequences."""
    S, A = mdp.n_states, mdp.n_actions
    P, r, pi, rho, g = mdp.P, mdp.r, pol.probs, mdp.rho, mdp.gamma
    scores = pol.scores
    total = np.zeros(pol.n_params)
    for path in itertools.product(range(S * A), repeat=H):
        sa = [divmod(k, A) for k in path]
        prob = rho[sa[0][0]] * pi[sa[0]]
        for (s, a), (s2, a2) in zip(sa[:-1], sa[1:]):
            prob *= P[s, a, s2] * pi[s2, a2]
        if prob == 0.0:
            continue
        cum = np.zeros(pol.n_params)
        est = np.zeros(pol.n_params)
        for t, (s, a) in enumerate(sa):
            cum = cum + scores[s, a]
            est = est + g**t * r[s, a] * cum
        total += prob * est
    return total


def lemma_length(name, gamma, alpha=0.0, horizon=None):
    """Expected trajectory length: H; 1/(1-p) (Lemmas 1-2); H1 + H2 - 1 for the Q-PGT family."""
    p = gamma ** (1.0 - alpha)
    if name == "gpomdp":
        return float(horizon)
    if name in ("ugpomdp", "alpha_ugpomdp"):
        return 1.0 / (1.0 - p)
    if name in ("qpgt", "alpha_qpgt", "rpg"):
        if name == "rpg":
            p = math.sqrt(gamma)
        return 1.0 / (1.0 - gamma) + 1.0 / (1.0 - p) - 1.0
    raise KeyError(name)


def direct_moments(mdp, pol, name, alpha=0.0, horizon=None):
    """Exact moments from upg_theory.exact_moments, bypassing the estimator registry."""
    if name == "gpomdp":
        return em.gpomdp_moments(mdp, pol, horizon)
    if name in ("ugpomdp", "alpha_ugpomdp"):
        return em.alpha_ugpomdp_moments(mdp, pol, alpha)
    if name in ("qpgt", "alpha_qpgt"):
        return em.alpha_qpgt_moments(mdp, pol, alpha)
    if name == "rpg":
        return em.alpha_qpgt_moments(mdp, pol, 0.5)
    raise KeyError(name)


@pytest.fixture(scope="module")
def mdp_pol():
    mdp = ef.default_mdp()
    return mdp, ef.default_policy(mdp)


# ----------------------------------------------------------------------------------------
# defaults
# ----------------------------------------------------------------------------------------
def test_default_mdp_and_policy_are_fixed_and_small():
    a, b = ef.default_mdp(), ef.default_mdp()
    assert (a.n_states, a.n_actions, a.gamma) == (4, 2, 0.9)
    assert np.array_equal(a.P, b.P) and np.array_equal(a.r, b.r)  # seeded: identical every call
    pa, pb = ef.default_policy(a), ef.default_policy(b)
    assert np.array_equal(pa.probs, pb.probs)
    assert np.ptp(pa.probs) > 0.05  # not the uniform policy


# ----------------------------------------------------------------------------------------
# 1. tightness (Theorem 8)
# ----------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def tight(mdp_pol):
    mdp, pol = mdp_pol
    return ef.tightness_data(mdp, pol, alphas=[0.0, 0.3, 0.6, 0.9], gammas=[0.5, 0.9, 0.97])


def test_theorem8_tightness_ratios_are_finite_positive_and_at_most_one(tight):
    for ratio in (tight.ratio_ugpomdp, tight.ratio_qpgt):
        assert ratio.shape == (3, 4)
        assert np.all(np.isfinite(ratio)) and np.all(ratio > 0)
        # Theorem 8 / eq. (29): E||g||^2 <= nu. 1e-9 relative slack covers the rounding of the
        # exact second moments (LU solves, condition number ~1/(1-gamma)^2 ~ 1e3 here).
        assert np.all(ratio <= 1.0 + 1e-9)


@pytest.mark.parametrize("i, j", [(1, 1), (2, 2), (0, 3)])
def test_tightness_cell_equals_direct_moments_over_printed_nu(tight, mdp_pol, i, j):
    mdp, pol = mdp_pol
    g, a = tight.gamma[i], tight.alpha[j]
    assert a > 0  # the printed forms (30), (31) are 0/0 at alpha = 0
    G2, r_max = g2_by_sum(pol), float(np.max(np.abs(mdp.r)))
    x = g**a
    nu_u = G2 * r_max**2 * printed_f1(x, g)
    nu_q = G2 * r_max**2 * printed_f2(x, g) / (1 - g) ** 2
    m_u = direct_moments(FiniteMDP(mdp.P, mdp.r, mdp.rho, g), pol, "alpha_ugpomdp", alpha=a).second_moment
    m_q = direct_moments(FiniteMDP(mdp.P, mdp.r, mdp.rho, g), pol, "alpha_qpgt", alpha=a).second_moment
    # the printed forms lose ~ (1-x)^-3 relative digits to cancellation: x <= 0.97^0.3 ~ 0.991
    # gives at most ~1e6 * 1e-16 = 1e-10; 1e-8 leaves room
    assert tight.nu_ugpomdp[i, j] == pytest.approx(nu_u, rel=1e-8)
    assert tight.nu_qpgt[i, j] == pytest.approx(nu_q, rel=1e-8)
    # same exact moments by another call path: only rounding differences (1e-12)
    assert tight.second_moment_ugpomdp[i, j] == pytest.approx(m_u, rel=1e-12)
    assert tight.second_moment_qpgt[i, j] == pytest.approx(m_q, rel=1e-12)
    assert tight.ratio_ugpomdp[i, j] == pytest.approx(m_u / nu_u, rel=1e-8)
    assert tight.ratio_qpgt[i, j] == pytest.approx(m_q / nu_q, rel=1e-8)


def test_tightness_alpha_zero_column_uses_the_limit_of_f1_and_f2(tight, mdp_pol):
    mdp, pol = mdp_pol
    G2, r_max = g2_by_sum(pol), float(np.max(np.abs(mdp.r)))
    g = tight.gamma
    # limits x -> 1 of (30), (31): (1+2g)/(1-g)^3 and (1+g)/(1-g)^2 (hand derivation, Lemma 7)
    assert tight.nu_ugpomdp[:, 0] == pytest.approx(G2 * r_max**2 * (1 + 2 * g) / (1 - g) ** 3, rel=1e-12)
    assert tight.nu_qpgt[:, 0] == pytest.approx(G2 * r_max**2 * (1 + g) / (1 - g) ** 4, rel=1e-12)
    assert tight.G2 == pytest.approx(G2, rel=1e-14)  # same max over states, two summation orders


def test_tightness_rejects_alpha_one():
    with pytest.raises(ValueError, match="alphas"):
        ef.tightness_data(alphas=[0.5, 1.0], gammas=[0.9])


# ----------------------------------------------------------------------------------------
# 2. bias
# ----------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def bias(mdp_pol):
    return ef.bias_data(*mdp_pol)


def test_gpomdp_bias_for_short_horizons_equals_trajectory_enumeration(mdp_pol):
    mdp, pol = mdp_pol
    data = ef.bias_data(mdp, pol, horizons=[1, 2, 3])
    grad = policy_gradient(mdp, pol)
    for k, H in enumerate([1, 2, 3]):
        expected = np.linalg.norm(brute_force_gpomdp_mean(mdp, pol, H) - grad)
        # enumeration sums 8^H products of probabilities: rounding ~1e-15 relative to ||E g||;
        # the bias is a difference E g - grad J, so relative to ||bias|| the error grows by
        # ||grad J|| / ||bias|| (<= ~1e3 at H <= 3 here) and the solve's ~1e-13: 1e-10
        assert data.bias_gpomdp[k] == pytest.approx(expected, rel=1e-10)


def test_gpomdp_bias_decreases_in_horizon_until_rounding(bias):
    b = bias.bias_gpomdp
    assert bias.horizon[0] == 1 and np.all(np.diff(bias.horizon) > 0)
    above = b > 1e3 * bias.rounding_level  # rounding noise (~eps ||grad J||) is not monotone
    assert above.sum() >= 20
    assert np.all(np.diff(b[above]) < 0)
    # decays like gamma^H: over the monotone range the log-slope per step is within 20% of
    # log(gamma) (a geometric tail sum times a bounded mixing factor)
    h, lb = bias.horizon[above], np.log(b[above])
    slope = np.polyfit(h[len(h) // 2:], lb[len(h) // 2:], 1)[0]
    assert slope == pytest.approx(np.log(bias.gamma), rel=0.2)


def test_gamma_power_reference_matches_at_h1_and_has_ratio_gamma(bias):
    ref = bias.reference
    assert ref[0] == bias.bias_gpomdp[0]  # scaled to agree exactly at H = 1
    expected = bias.bias_gpomdp[0] * bias.gamma ** (bias.horizon - 1.0)
    assert ref == pytest.approx(expected, rel=1e-13)  # powers vs np.power: 1 ulp per factor


def test_lemma1_ugpomdp_bias_is_zero_up_to_rounding(bias, mdp_pol):
    mdp, pol = mdp_pol
    # the same eq. (5) solve on the same inputs; the norm may be taken in another order: 1e-14
    assert bias.grad_norm == pytest.approx(np.linalg.norm(policy_gradient(mdp, pol)), rel=1e-14)
    # the two exact computations (moment recursion vs eq. 5) differ only by rounding of 8x8
    # solves with condition ~1/(1-gamma) = 10: a few hundred eps of ||grad J||
    assert bias.bias_ugpomdp <= 1e3 * bias.rounding_level
    # power check: the truncated estimator at the effective horizon is visibly biased
    k = int(np.searchsorted(bias.horizon, 10))  # first H >= 1/(1 - gamma) = 10
    assert bias.bias_gpomdp[k] > 1e6 * bias.rounding_level


# ----------------------------------------------------------------------------------------
# 3. mc_convergence
# ----------------------------------------------------------------------------------------
N_MC = 4000


@pytest.fixture(scope="module")
def mc(mdp_pol):
    return ef.mc_convergence_data(*mdp_pol, n=N_MC, rng=123, n_points=25)


def test_mc_band_equals_exact_sqrt_variance_over_n(mc, mdp_pol):
    mdp, pol = mdp_pol
    grad = policy_gradient(mdp, pol)
    params = {"ugpomdp": {}, "alpha_ugpomdp": {"alpha": 0.5}, "qpgt": {}, "rpg": {},
              "gpomdp": {"horizon": 10}}
    assert list(mc.names) == list(params)
    assert mc.n[0] == 1 and mc.n[-1] == N_MC
    for k, name in enumerate(mc.names):
        m = direct_moments(mdp, pol, name, **params[name])
        var = m.second_moment - m.mean @ m.mean
        b2 = float(np.sum((m.mean - grad) ** 2)) if name == "gpomdp" else 0.0
        # same exact numbers, different arithmetic order: 1e-12 relative
        assert mc.variance[k] == pytest.approx(var, rel=1e-12)
        # the band adds b2, where GPOMDP's bias is a difference of O(||G||) numbers (cancellation
        # of up to ~3 digits); 1e-10 still detects a wrong n or a missing term (>= 1e-4 changes)
        assert mc.band[k] == pytest.approx(np.sqrt(b2 + var / mc.n), rel=1e-10)
        assert bool(mc.unbiased[k]) == (name != "gpomdp")


def test_mc_running_error_stays_within_chebyshev_band(mc):
    # E||mean_n - grad J||^2 = band^2 exactly, so by Markov P(err > 10 band) <= 1/100 at each
    # checked n; checking the final n of 4 unbiased estimators gives family-wise error <= 4%.
    # The seed is fixed, so the outcome is deterministic.
    unb = mc.unbiased.astype(bool)
    assert np.all(mc.error[unb, -1] <= 10 * mc.band[unb, -1])
    # power check: the same criterion without the bias term rejects GPOMDP(H = 10)
    k = int(np.flatnonzero(~unb)[0])
    sd_only = np.sqrt(mc.variance[k] / mc.n[-1])
    assert mc.error[k, -1] > 10 * sd_only
    # plateau at the bias: |error - bias| <= ||mean_n - E g||, whose RMS is sd_only (~0.1 bias
    # here), so rel = 0.5 is ~5 standard deviations (Markov on the square: P <= 1/22; seeded)
    assert mc.error[k, -1] == pytest.approx(mc.bias_norm[k], rel=0.5)


def test_mc_convergence_is_reproducible_from_its_seed(mdp_pol, mc):
    again = ef.mc_convergence_data(*mdp_pol, n=N_MC, rng=123, n_points=25)
    other = ef.mc_convergence_data(*mdp_pol, n=N_MC, rng=124, n_points=25)
    assert np.array_equal(again.error, mc.error)
    assert not np.array_equal(other.error, mc.error)
    assert mc.seed == 123


# ----------------------------------------------------------------------------------------
# 4. mse_budget
# ----------------------------------------------------------------------------------------
BUDGETS = np.array([30.0, 1e3, 1e5, 1e7])


@pytest.fixture(scope="module")
def mse(mdp_pol):
    return ef.mse_budget_data(*mdp_pol, budgets=BUDGETS, scan_horizons=np.arange(1, 121))


def _row_spec(label):
    if label.startswith("GPOMDP"):
        return "gpomdp", {"horizon": int(label.split("H=")[1].rstrip(")"))}
    if label == "UGPOMDP":
        return "ugpomdp", {}
    if label == "Q-PGT":
        return "qpgt", {}
    if label.startswith("RPG"):
        return "rpg", {}
    if "UGPOMDP" in label:
        return "alpha_ugpomdp", {"alpha": float(label.split("=")[1].rstrip(")$"))}
    raise KeyError(label)


def test_mse_rows_equal_bias_sq_plus_variance_times_length_over_budget(mse, mdp_pol):
    mdp, pol = mdp_pol
    grad = policy_gradient(mdp, pol)
    names = [_row_spec(str(lab))[0] for lab in mse.labels]
    assert names.count("gpomdp") == 4 and names.count("alpha_ugpomdp") == 3
    assert {"ugpomdp", "qpgt", "rpg"} <= set(names)
    for k, lab in enumerate(mse.labels):
        name, params = _row_spec(str(lab))
        m = direct_moments(mdp, pol, name, **params)
        b2 = float(np.sum((m.mean - grad) ** 2))
        var = m.second_moment - m.mean @ m.mean
        length = lemma_length(name, mdp.gamma, params.get("alpha", 0.0), params.get("horizon"))
        # expected lengths are closed forms (Lemmas 1-2): exact moments reproduce them to 1e-12
        assert mse.expected_length[k] == pytest.approx(length, rel=1e-12)
        expected = b2 + var * length / BUDGETS
        # same exact moments; b2 is a squared difference of O(||G||) numbers (cancellation of a few
        # digits, see the bias test), hence 1e-10; abs 1e-28 = (1e-14 ||G||)^2-level floor for
        # the unbiased rows, whose b2 is pure rounding
        assert mse.mse[k] == pytest.approx(expected, rel=1e-10, abs=1e-28)
        if name != "gpomdp":
            # unbiased (Lemmas 1-2): bias^2 is rounding only, ~(1e3 eps ||G||)^2
            assert mse.bias_sq[k] <= (1e-12 * np.linalg.norm(grad)) ** 2


def test_gpomdp_best_horizon_is_the_argmin_of_the_scan(mse, mdp_pol):
    mdp, pol = mdp_pol
    grad = policy_gradient(mdp, pol)
    scan = []
    for H in mse.scan_horizon:
        m = direct_moments(mdp, pol, "gpomdp", horizon=int(H))
        scan.append(np.sum((m.mean - grad) ** 2) + (m.second_moment - m.mean @ m.mean) * H / BUDGETS)
    scan = np.array(scan)
    # as for the MSE rows: bias^2 from a cancelling difference, variance from exact moments: 1e-10
    assert mse.scan_mse == pytest.approx(scan, rel=1e-10)
    best = mse.scan_horizon[np.argmin(scan, axis=0)]
    assert np.array_equal(mse.best_horizon, best)
    assert mse.best_mse == pytest.approx(scan.min(axis=0), rel=1e-10)


def test_gpomdp_best_horizon_grows_with_budget(mse):
    # Topkis: argmin_H b(H)^2 + H Var(H) / B is non-decreasing in B when H Var(H) increases in H
    h_var = mse.scan_mse[:, 0] - mse.scan_mse[:, -1]  # = H Var(H) (1/B_0 - 1/B_-1)
    assert np.all(np.diff(h_var) > 0)
    assert np.all(np.diff(mse.best_horizon) >= 0)
    assert mse.best_horizon[-1] > mse.best_horizon[0]


def test_mse_budget_rejects_non_positive_budget():
    with pytest.raises(ValueError, match="budgets"):
        ef.mse_budget_data(budgets=[0.0, 10.0])


# ----------------------------------------------------------------------------------------
# rendering
# ----------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def small_data(mdp_pol, tight, mc):
    mdp, pol = mdp_pol
    return {
        "tightness": tight,
        "bias": ef.bias_data(mdp, pol, horizons=np.arange(1, 40)),
        "mc_convergence": mc,
        "mse_budget": ef.mse_budget_data(mdp, pol, budgets=np.geomspace(10, 1e6, 8),
                                         scan_horizons=np.arange(1, 60)),
    }


@pytest.mark.parametrize("name", list(ef.EXACT_FIGURES))
def test_every_exact_figure_renders_to_non_empty_png_and_pdf(name, small_data, tmp_path):
    spec = ef.EXACT_FIGURES[name]
    data = small_data[name]
    assert isinstance(data, ef.FigureData)
    assert any(word in data.title for word in ("eq.", "Lemma", "Theorem"))  # names its source
    fig = spec.figure(data)
    paths = output.write_figure(fig, tmp_path, name, formats=("png", "pdf"))
    assert [p.name for p in paths] == [f"{name}.png", f"{name}.pdf"]
    png, pdf = (p.read_bytes() for p in paths)
    assert png.startswith(PNG_MAGIC) and len(png) > 5000
    assert pdf.startswith(PDF_MAGIC) and len(pdf) > 2000
    arrays = data.arrays()
    [npz] = output.write_data(tmp_path, name, **arrays)
    with np.load(npz, allow_pickle=False) as z:
        assert set(z.files) == set(arrays)


def test_exact_figure_registry_lists_four_figures_and_only_mc_convergence_is_random():
    assert list(ef.EXACT_FIGURES) == ["tightness", "bias", "mc_convergence", "mse_budget"]
    assert [s.random for s in ef.EXACT_FIGURES.values()] == [False, False, True, False]


def test_data_functions_accept_another_mdp_and_policy():
    mdp = random_mdp(3, 3, gamma=0.8, branching=2, rng=5)
    pol = SoftmaxPolicy(np.arange(9.0).reshape(3, 3) / 4)
    d = ef.bias_data(mdp, pol, horizons=[1, 5, 9])
    assert d.gamma == 0.8 and d.bias_gpomdp.shape == (3,)
    assert d.bias_ugpomdp <= 1e3 * d.rounding_level  # Lemma 1 on a sparse-branching kernel


# ----------------------------------------------------------------------------------------
# legibility of the exact figures
# ----------------------------------------------------------------------------------------
def _style(line):
    from matplotlib.colors import to_rgba

    return (to_rgba(line.get_color()), line.get_linestyle(), str(line.get_marker()))


def _marker_indices(line, n):
    every = line.get_markevery()
    if line.get_marker() in (None, "", "None"):
        return set()
    if every is None:
        return set(range(n))
    start, step = every
    return set(range(start, n, step))


def test_mse_budget_draws_every_row_once_with_distinct_styles(mdp_pol):
    mdp, pol = mdp_pol
    data = ef.mse_budget_data(mdp, pol)  # the default 61 budgets, as drawn in the README
    fig = ef.mse_budget_figure(data)
    curves, dots = fig.axes[0], fig.axes[1]
    lines = [ln for ln in curves.lines if not ln.get_label().startswith("_")]
    styles = [_style(ln) for ln in lines]
    assert len(set(styles)) == len(styles)  # distinct (colour, line style, marker) triples
    drawn = {ln.get_label(): ln.get_ydata() for ln in lines}
    unbiased = [k for k, lab in enumerate(data.labels) if not str(lab).startswith("GPOMDP")]
    for k, lab in enumerate(data.labels):
        if str(lab).startswith("GPOMDP"):
            np.testing.assert_array_equal(drawn[str(lab)], data.mse[k])  # panel (a): the row itself
    np.testing.assert_array_equal(drawn["GPOMDP, best $H$ per budget"], data.best_mse)
    # panel (b): the unbiased rows as their constant B * MSE = Var E[L], one dot each, labelled
    [dot_line] = dots.lines
    np.testing.assert_array_equal(dot_line.get_xdata(),
                                  data.variance[unbiased] * data.expected_length[unbiased])
    labels = [t.get_text() for t in dots.get_yticklabels()]
    assert labels == [str(data.labels[k]) for k in unbiased]
    for k in unbiased:
        # unbiased rows are Var E[L] / B up to bias^2 ~ 1e-30 (rounding): the dot is the row
        np.testing.assert_allclose(data.mse[k] * data.budget,
                                   data.variance[k] * data.expected_length[k], rtol=1e-12)


def test_mc_convergence_band_has_a_legend_entry(mc):
    from matplotlib.collections import PolyCollection

    fig = ef.mc_convergence_figure(mc)
    panels = [ax for ax in fig.axes if ax.get_visible()]
    assert len(panels) == len(mc.labels)
    [legend] = fig.legends  # one legend below the panels, shared by all
    legend_texts = [t.get_text() for t in legend.get_texts()]
    bands = [(h, t) for h, t in zip(legend.legend_handles, legend_texts)
             if isinstance(h, PolyCollection) or type(h).__name__ == "Rectangle"]
    assert len(bands) == 1 and r"\pm" in bands[0][1]
    assert any("RMS" in t for t in legend_texts)
    for ax in panels:
        assert sum(isinstance(c, PolyCollection) for c in ax.collections) == 1


# ----------------------------------------------------------------------------------------
# engine backend of the Monte Carlo figure
# ----------------------------------------------------------------------------------------
def test_mc_convergence_data_is_bitwise_the_same_with_either_engine_backend():
    pytest.importorskip("numba")
    mdp = ef.default_mdp()
    policy = ef.default_policy(mdp)
    base = ef._default_mc_estimators(mdp.gamma)

    def run(backend):
        specs = [(name, {**params, "backend": backend}, label) for name, params, label in base]
        return ef.mc_convergence_data(mdp, policy, n=500, rng=11, estimators=specs)

    numpy_run, numba_run = run("numpy"), run("numba")
    np.testing.assert_array_equal(numpy_run.error, numba_run.error)
    np.testing.assert_array_equal(numpy_run.band, numba_run.band)


def test_mc_convergence_figure_loads_no_compiled_kernel_for_its_small_run():
    import subprocess
    import sys

    pytest.importorskip("numba")
    code = ("from figures import exact_figures as ef; ef.mc_convergence_data(n=200, rng=0); "
            "from upg_theory import _engine_numba as k; "
            "print(sum(len(f.signatures) for f in vars(k).values() if hasattr(f, 'signatures')))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "0"
    # and the same check sees a kernel once the numba backend is used
    used = code.replace("rng=0)", "rng=0, estimators=[('ugpomdp', {'backend': 'numba'}, 'U')])")
    out = subprocess.run([sys.executable, "-c", used], capture_output=True, text=True, check=True)
    assert int(out.stdout.strip()) > 0


def test_mse_budget_rows_are_bitwise_the_checks_mse_formula():
    from upg_theory.checks.mse_budget import mse

    data = ef.mse_budget_data()
    for row, b2, var, length in zip(data.mse, data.bias_sq, data.variance, data.expected_length):
        np.testing.assert_array_equal(row, mse(b2, var, length, data.budget))
    # and the formula itself, written out: ||b||^2 + Var E[L] / B
    np.testing.assert_allclose(data.mse[0], data.bias_sq[0] + data.variance[0] * data.expected_length[0]
                               / data.budget, rtol=4 * np.finfo(float).eps)  # two roundings


def test_the_figures_command_does_not_import_scipy_stats():
    """scipy.stats (most of a second of start-up) is imported only by code that tests something:
    the figures use the checks package's formulas but run no statistical test."""
    import subprocess
    import sys

    code = ("import sys, tempfile; from figures.runner import run_figures; "
            "run_figures(tempfile.mkdtemp(), grid=4, formats='png'); "
            "print(sorted(m for m in ('upg_theory.checks', 'scipy.stats') if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "['upg_theory.checks']"  # the MSE formula is the checks package's
