"""The learning-curve figures of ``upg-theory experiments`` show what the tests use.

* the drawn series is the normalised J of the claims, (J - J0)/(J* - J0), mean over the runs
  (and its area is the claims' per-iteration statistic);
* the bands stay inside the attainable range [J_min, J*] in normalised units;
* a per-transition panel marks the budget its test used; every panel notes the transitions per
  iteration of each estimator;
* no legend over the data, no text cut by the canvas (the helpers of test_figures_legibility).

The runs are real training runs on a small random MDP (seeded, deterministic) or synthetic curves
built to push a t-band beyond J* and below J_min.
"""

from __future__ import annotations

import numpy as np
import pytest
from matplotlib.collections import PolyCollection

from figures import layout
from figures.learning_curves import BUDGET_LABEL
from tabular_mdps import SoftmaxPolicy, evaluate, random_mdp
from test_figures_legibility import _clipped_texts, _covered_data
from upg_theory.experiments import (ESTIMATORS, claims, curves, outputs, prepare_instance,
                                    train)
from upg_theory.experiments.claims import CLAIMS

LABELS = ("gpomdp_H", "ugpomdp", "alpha_ugpomdp_0.5")
K, M, R = 8, 4, 6


def _cfg(label):
    return next(e for e in ESTIMATORS if e.label == label)


@pytest.fixture(scope="module")
def trained():
    """Three instances (one γ) with R real runs of GPOMDP, UGPOMDP and 0.5-UGPOMDP each."""
    insts, data = [], {}
    for i in range(3):
        mdp = random_mdp(4, 2, gamma=0.99, rng=np.random.default_rng(40 + i))
        inst = prepare_instance(f"m{i}", mdp, 0.99)
        runs = {}
        for j, lab in enumerate(LABELS):
            est = _cfg(lab).make(inst.gamma)
            tr = [train(inst.mdp, inst.theta0, est, inst.eta, K, M, s)
                  for s in np.random.SeedSequence([i, j]).spawn(R)]
            runs[lab] = (np.array([t.J for t in tr]), np.array([t.interactions for t in tr]))
        insts.append(inst)
        data[inst.key] = runs
    return insts, data


def _figure(insts, data, name, axis, labels=LABELS):
    all_curves = {i.key: outputs.instance_curves(i, data[i.key], list(labels), 41) for i in insts}
    panels = outputs.figure_panels(insts, all_curves, insts[0].gamma, labels, axis, name)
    from figures.learning_curves import learning_curves_figure

    fig = learning_curves_figure(panels, labels, {lab: _cfg(lab).display for lab in labels},
                                 xlabel="x", ylabel="normalised J",
                                 title="t\n" + outputs.CAPTION.format(runs=R))
    return fig, panels, all_curves


def _series(ax):
    return {ln.get_label(): ln for ln in ax.lines}


def test_plotted_series_is_the_normalised_J_the_claims_use(trained):
    insts, data = trained
    fig, _, _ = _figure(insts, data, "fig3", "iterations")
    for ax, inst in zip(fig.axes, insts):
        lines = _series(ax)
        J0 = evaluate(inst.mdp, SoftmaxPolicy(inst.theta0)).J
        for lab in LABELS:
            y = np.asarray(lines[_cfg(lab).display].get_ydata(), dtype=float)
            J = data[inst.key][lab][0]
            # by formula, from J0 evaluated again here: rounding level of one division
            np.testing.assert_allclose(y, ((J - J0) / (inst.J_star - J0)).mean(axis=0),
                                       rtol=1e-10, atol=1e-12)
            # the trapezoid area of the drawn mean is the mean of the claims' per-run areas
            stats, _ = claims.statistic(inst, data[inst.key], [lab], "iterations")
            area = 0.5 * (y[:-1] + y[1:]).sum() / K
            assert area == pytest.approx(stats[lab].mean(), rel=1e-12, abs=1e-14)


def test_per_transition_series_is_the_mean_normalised_J_in_force_by_hand(trained):
    insts, data = trained
    fig, panels, all_curves = _figure(insts, data, "fig9", "interactions", ("gpomdp_H", "ugpomdp"))
    inst, ax = insts[0], fig.axes[0]
    grid = all_curves[inst.key]["grid"]
    J, inter = data[inst.key]["ugpomdp"]
    Jn = claims.curves.normalise(J, inst.J0, inst.J_star)
    by_hand = np.full(grid.size, np.nan)
    for g, t in enumerate(grid):
        if np.all(inter[:, -1] >= t):   # every run still going: the mean is drawn
            by_hand[g] = np.mean([Jn[i, np.flatnonzero(inter[i] <= t)[-1]] for i in range(R)])
    y = np.asarray(_series(ax)[_cfg("ugpomdp").display].get_ydata(), dtype=float)
    np.testing.assert_array_equal(np.isnan(y), np.isnan(by_hand))
    # the same values averaged in another order: rounding level
    np.testing.assert_allclose(y[~np.isnan(y)], by_hand[~np.isnan(by_hand)], rtol=1e-12)


def _band_limits(ax):
    """(lowest, highest) y of every band polygon of ``ax``."""
    ys = np.concatenate([p.vertices[:, 1] for c in ax.collections if isinstance(c, PolyCollection)
                         for p in c.get_paths()])
    ys = ys[np.isfinite(ys)]
    return ys.min(), ys.max()


def test_bands_stay_within_the_attainable_range_in_normalised_units():
    mdp = random_mdp(4, 2, gamma=0.9, rng=np.random.default_rng(3))
    inst = prepare_instance("b", mdp, 0.9)
    J_min = curves.worst_value(mdp)
    floor = (J_min - inst.J0) / (inst.J_star - inst.J0)
    # runs at J* but one at J_min, and runs at J_min but one at J*: the t-bands of both leave
    # the attainable range on the side where the runs pile up
    high = np.full((5, K + 1), inst.J_star)
    high[0] = J_min
    low = np.full((5, K + 1), J_min)
    low[0] = inst.J_star
    inter = np.tile(np.arange(K + 1) * 10, (5, 1))
    data = {inst.key: {"ugpomdp": (high, inter), "gpomdp_H": (low, inter)}}
    for lab, J in (("ugpomdp", high), ("gpomdp_H", low)):   # power check: unclipped they leave it
        _, lo, hi = curves.band(curves.normalise(J, inst.J0, inst.J_star))
        assert hi.max() > 1.0 + 0.1 or lo.min() < floor - 0.1
    for name, axis in (("fig9", "interactions"), ("fig3", "iterations")):
        fig, _, _ = _figure([inst], data, name, axis, ("gpomdp_H", "ugpomdp"))
        ax = fig.axes[0]
        lo, hi = _band_limits(ax)
        # clipped exactly: np.clip returns the bounds themselves
        assert floor <= lo and hi <= 1.0, (axis, lo, hi)
        assert lo == pytest.approx(floor, abs=1e-12) and hi == pytest.approx(1.0, abs=1e-12)
        assert floor < 0.0   # J_min < J0 here: "0" would cut off runs that fall below the start


def _vertical_lines(ax):
    return [ln for ln in ax.lines if ln.get_label() == BUDGET_LABEL]


@pytest.mark.parametrize("name", [g[0] for g in outputs.FIGURE_GROUPS if g[2] == "interactions"])
def test_budget_line_is_at_the_budget_the_test_used(trained, name):
    insts, data = trained
    _, labels, _, _, claim_id = next(g for g in outputs.FIGURE_GROUPS if g[0] == name)
    c = next(c for c in CLAIMS if c.id == claim_id)
    # the runs of the claim's estimators, whatever their names: reuse the trained ones
    runs = {lab: data[insts[0].key][LABELS[i % 3]] for i, lab in enumerate(labels)}
    scaled = {lab: (J, inter * (i + 1)) for i, (lab, (J, inter)) in enumerate(runs.items())}
    d = {insts[0].key: scaled}
    fig, _, _ = _figure(insts[:1], d, name, "interactions", labels)
    [line] = _vertical_lines(fig.axes[0])
    finding = claims.evaluate_claim(c, insts[:1], d)
    budgets = {r["budget"] for r in finding.rows if r.get("checkable", True)}
    by_hand = min(float(inter[:, -1].min()) for _, inter in scaled.values())
    assert budgets == {by_hand}
    assert np.all(np.asarray(line.get_xdata(), dtype=float) == by_hand)


def test_per_iteration_panels_have_no_budget_line(trained):
    insts, data = trained
    fig, _, _ = _figure(insts, data, "fig3", "iterations")
    assert not any(_vertical_lines(ax) for ax in fig.axes)


def test_every_panel_notes_the_transitions_per_iteration_of_each_estimator(trained):
    insts, data = trained
    fig, _, _ = _figure(insts, data, "fig3", "iterations")
    for ax, inst in zip(fig.axes, insts):
        note = ax.get_xlabel().splitlines()[-1]
        for lab, short in (("gpomdp_H", "G(H)"), ("ugpomdp", "U"), ("alpha_ugpomdp_0.5", "U.5")):
            inter = data[inst.key][lab][1]
            per_it = inter[:, -1].mean() / K
            shown = f"{per_it / 1000:.3g}k" if per_it >= 1000 else f"{per_it:.3g}"
            assert f"{short} {shown}" in note, (note, lab)


def test_the_caption_says_which_normalisation_and_band(trained):
    insts, data = trained
    fig, _, _ = _figure(insts, data, "fig3", "iterations")
    title = fig._suptitle.get_text()
    assert "(J − J0)/(J* − J0)" in title and "clipped to the attainable [J_min, J*]" in title


@pytest.mark.parametrize("name, axis, labels, scale", [
    ("fig3", "iterations", LABELS, 1),
    # transitions scaled to the hundreds of thousands of the default run: the longest tick labels
    ("fig4_per_transition", "interactions", ("ugpomdp", "gpomdp_H", "alpha_ugpomdp_0.5"), 120),
])
def test_learning_figure_no_legend_over_data_and_no_text_clipped(trained, tmp_path, name, axis,
                                                                 labels, scale):
    from figures.output import write_figure

    insts, data = trained
    data = {k: {lab: (J, inter * scale) for lab, (J, inter) in v.items()} for k, v in data.items()}
    fig, _, _ = _figure(insts, data, name, axis, labels)
    write_figure(fig, tmp_path, name, formats=("png",), dpi=110)
    with layout.at_dpi(fig, 110):
        renderer = fig.canvas.get_renderer()
        covered = _covered_data(fig, renderer)
        clipped = _clipped_texts(fig, renderer)
    assert not covered and not clipped, (covered, clipped)
    for ax in fig.axes:   # tick labels of an axis side by side, none over its neighbour
        with layout.at_dpi(fig, 110):
            boxes = sorted((t.get_window_extent(renderer) for t in ax.get_xticklabels()
                            if t.get_visible() and t.get_text()), key=lambda b: b.x0)
        assert all(a.x1 <= b.x0 for a, b in zip(boxes, boxes[1:])), [t.get_text() for t in
                                                                      ax.get_xticklabels()]


def test_shipped_figure_groups_cover_the_per_transition_claims():
    marked = {g[4] for g in outputs.FIGURE_GROUPS if g[2] == "interactions"}
    ids = {c.id for c in CLAIMS}
    assert marked <= ids
    per_transition = {c.id for c in CLAIMS if c.axis == "interactions"}
    # every per-transition claim but the non-inferiority twins of a drawn superiority claim
    assert per_transition - marked == {"fig3.alpha05_competitive_with_ugpomdp_per_transition"}
