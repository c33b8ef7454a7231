"""Data files (npz + csv) and figures of the experiments, all through the one atomic writer."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from . import curves
from .store import write_npz

__all__ = ["FIGURE_GROUPS", "CAPTION", "instance_curves", "figure_panels", "write_curve_data", "write_statistics",
           "write_figures", "write_text"]

#: (name, labels, axis, title, claim): the paper's figures redrawn with exact J; ``claim`` is the
#: finding whose test budget a per-transition figure marks (its estimators are the figure's).
FIGURE_GROUPS = (
    ("fig3", ("gpomdp_H", "ugpomdp", "alpha_ugpomdp_0.5"), "iterations",
     "GPOMDP vs UGPOMDP vs 0.5-UGPOMDP (cf. Fig. 3)", None),
    ("fig3_per_transition", ("ugpomdp", "alpha_ugpomdp_0.5"), "interactions",
     "0.5-UGPOMDP vs UGPOMDP per environment interaction (Fig. 3's sample-complexity reading)",
     "fig3.alpha05_outperforms_ugpomdp_per_transition"),
    ("fig4", ("ugpomdp", "alpha_ugpomdp_0.25", "alpha_ugpomdp_0.5", "alpha_ugpomdp_0.75"),
     "iterations", "α-UGPOMDP, α = 0, 0.25, 0.5, 0.75 (cf. Fig. 4)", None),
    ("fig4_per_transition", ("ugpomdp", "alpha_ugpomdp_0.25", "alpha_ugpomdp_0.5",
                             "alpha_ugpomdp_0.75"), "interactions",
     "α-UGPOMDP per environment interaction (Fig. 4's sample-complexity reading)",
     "fig4.alpha075_ranking_per_transition"),
    ("fig5", ("ugpomdp", "rpg", "qpgt"), "iterations", "UGPOMDP vs RPG vs Q-PGT (cf. Figs. 5, 10)",
     None),
    ("fig9", ("gpomdp_H", "ugpomdp"), "interactions",
     "GPOMDP vs UGPOMDP per environment interaction (cf. Fig. 9)",
     "fig9.ugpomdp_outperforms_gpomdp_per_interaction"),
    ("fig11", ("gpomdp_2H", "ugpomdp"), "iterations",
     "GPOMDP with H = 2/(1-γ) vs UGPOMDP (cf. Fig. 11)", None),
    ("fig12", ("gpomdp_2H", "ugpomdp"), "interactions",
     "GPOMDP with H = 2/(1-γ) vs UGPOMDP per interaction (cf. Fig. 12)",
     "fig12.ugpomdp_not_worse_than_gpomdp_2h_per_interaction"),
)

#: The caption line every learning-curve figure carries (what is drawn, which band).
CAPTION = ("normalised exact J, (J − J0)/(J* − J0) as the tests use it; mean of {runs} runs, "
           "95 % t-band clipped to the attainable [J_min, J*]")


def write_text(path, text: str) -> Path:
    from tabular_mdps.io import atomic_write

    data = text.encode("utf-8")
    atomic_write(path, lambda fh: fh.write(data))
    return Path(path)


def _fmt(x) -> str:
    x = float(x)
    return "nan" if np.isnan(x) else f"{x:.17g}"


def _budgets(inst, runs: dict) -> dict:
    """``{figure name: budget}`` of the per-transition figures: the budget B of the claim each
    marks (:func:`~.claims.budget` on that claim's estimators, as its test computes it)."""
    from .claims import CLAIMS, budget

    by_id = {c.id: c for c in CLAIMS}
    out = {}
    for name, _, axis, _, claim_id in FIGURE_GROUPS:
        c = by_id.get(claim_id)
        labs = sorted({x for p in c.pairs(inst.gamma) for x in p}) if c else []
        if axis == "interactions" and labs and all(lab in runs for lab in labs):
            out[name] = budget(runs, labs)
    return out


def instance_curves(inst, runs: dict, labels, grid_points: int) -> dict:
    """Curves of one instance against iterations and against a common interaction grid: raw J
    (the data files) and normalised J with clipped bands (the figures,
    :func:`~.curves.normalised_curves`), the transitions per iteration of every estimator and the
    test budgets of the per-transition figures."""
    labels = [lab for lab in labels if lab in runs]
    x_max = max(float(runs[lab][1][:, -1].min()) for lab in labels)
    grid = np.linspace(0.0, x_max, grid_points)
    it = {lab: curves.iteration_curves(runs[lab][0]) for lab in labels}
    ia = {lab: curves.interaction_curves(runs[lab][0], runs[lab][1], grid) for lab in labels}
    J_min = curves.worst_value(inst.mdp)
    norm = (inst.J0, inst.J_star, J_min)
    K = next(iter(runs.values()))[0].shape[1] - 1
    return {"labels": labels, "iterations": np.arange(K + 1), "grid": grid, "by_iteration": it,
            "by_interaction": ia, "J_min": J_min,
            "norm_by_iteration": {lab: curves.normalised_curves(runs[lab][0], *norm)
                                  for lab in labels},
            "norm_by_interaction": {lab: curves.normalised_curves(runs[lab][0], *norm,
                                                                  runs[lab][1], grid)
                                    for lab in labels},
            "per_iteration": {lab: curves.transitions_per_iteration(runs[lab][1])
                              for lab in labels},
            "budgets": _budgets(inst, runs)}


def write_curve_data(folder: Path, inst, c: dict) -> list[Path]:
    """``curves_<instance>.npz`` and two csv files (long format) for one instance."""
    stem = "curves_" + inst.key.replace("@", "_")
    arrays = {"iterations": c["iterations"], "interaction_grid": c["grid"],
              "labels": np.array(c["labels"]), "J0": np.float64(inst.J0),
              "J_star": np.float64(inst.J_star), "eta": np.float64(inst.eta)}
    if "J_min" in c:
        arrays["J_min"] = np.float64(c["J_min"])
    for name, B in c.get("budgets", {}).items():
        arrays[f"budget__{name}"] = np.float64(B)
    sources = [("iter", "by_iteration"), ("inter", "by_interaction"),
               ("iter_norm", "norm_by_iteration"), ("inter_norm", "norm_by_interaction")]
    for lab in c["labels"]:
        arrays[f"{lab}__eta"] = np.float64(inst.eta_for(lab))
        if "per_iteration" in c:
            arrays[f"{lab}__transitions_per_iteration"] = np.float64(c["per_iteration"][lab])
        for key, name in sources:
            for q in ("mean", "low", "high"):
                if name in c:
                    arrays[f"{lab}__{key}_{q}"] = c[name][lab][q]
    out = [write_npz(folder / f"{stem}.npz", arrays)]
    for key, xname, x, src in (("iterations", "iteration", c["iterations"], c["by_iteration"]),
                               ("interactions", "interactions", c["grid"], c["by_interaction"])):
        lines = [f"estimator,{xname},mean_J,ci95_low_J,ci95_high_J"]
        for lab in c["labels"]:
            s = src[lab]
            lines += [f"{lab},{_fmt(xi)},{_fmt(a)},{_fmt(b)},{_fmt(d)}"
                      for xi, a, b, d in zip(x, s["mean"], s["low"], s["high"])]
        out.append(write_text(folder / f"{stem}_{key}.csv", "\n".join(lines) + "\n"))
    return out


def write_statistics(folder: Path, instances, results: dict) -> list[Path]:
    """``statistics.csv``: per instance, estimator and run the final J and the per-iteration area."""
    lines = ["instance,estimator,run,J_final,J_final_normalised,auc_iterations,interactions_total"]
    for inst in instances:
        for lab, (J, inter) in results.get(inst.key, {}).items():
            Jn = curves.normalise(J, inst.J0, inst.J_star)
            auc = curves.auc_iterations(Jn)
            for i in range(J.shape[0]):
                lines.append(f"{inst.key},{lab},{i},{_fmt(J[i, -1])},{_fmt(Jn[i, -1])},"
                             f"{_fmt(auc[i])},{int(inter[i, -1])}")
    return [write_text(folder / "statistics.csv", "\n".join(lines) + "\n")]


def _transitions_note(c: dict, labs, short) -> str:
    """``transitions / iteration: G(H) 1.6k, U 1.6k`` (mean over the runs) for ``labs``."""
    def k(x):
        return f"{x / 1000:.3g}k" if x >= 1000 else f"{x:.3g}"

    return "transitions / iteration: " + ", ".join(f"{short.get(lab, lab)} {k(c['per_iteration'][lab])}"
                                                   for lab in labs)


def figure_panels(instances, all_curves: dict, gamma: float, labels, axis: str, name: str) -> list:
    """The panels of one learning-curve figure (normalised J; the budget on per-transition
    panels; the transitions per iteration of every estimator as the panel's note)."""
    from .report import SHORT

    panels = []
    for inst in instances:
        if inst.gamma != gamma or inst.key not in all_curves:
            continue
        c = all_curves[inst.key]
        labs = [lab for lab in labels if lab in c["labels"]]
        if not labs:
            continue
        per_it = axis == "iterations"
        src = c["norm_by_iteration"] if per_it else c["norm_by_interaction"]
        panels.append({"title": f"{inst.name}, γ = {gamma:g}",
                       "x": c["iterations"] if per_it else c["grid"],
                       "curves": {lab: src[lab] for lab in labs}, "J_star": 1.0,
                       "budget": None if per_it else c["budgets"].get(name),
                       "note": _transitions_note(c, labs, SHORT)})
    return panels


def write_figures(folder: Path, instances, all_curves: dict, protocol, formats=("png",)) -> list[Path]:
    """One figure per group of :data:`FIGURE_GROUPS` and γ; returns the files written."""
    from figures.learning_curves import learning_curves_figure
    from figures.output import write_figure

    display = {e.label: e.display for e in protocol.estimators}
    written = []
    for gamma in protocol.gammas:
        for name, labels, axis, title, _ in FIGURE_GROUPS:
            panels = figure_panels(instances, all_curves, gamma, labels, axis, name)
            if not panels:
                continue
            fig = learning_curves_figure(
                panels, labels, display,
                xlabel="iteration k" if axis == "iterations" else "transitions sampled",
                ylabel="normalised J", title=f"{title}\n{CAPTION.format(runs=protocol.runs)}")
            written += write_figure(fig, folder, f"learning_{name}_g{gamma:g}", formats=formats,
                                    dpi=110)
    return written
