"""Data files (npz + csv) and figures of the experiments, all through the one atomic writer."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from . import curves
from .store import write_npz

__all__ = ["FIGURE_GROUPS", "instance_curves", "write_curve_data", "write_statistics",
           "write_figures", "write_text"]

#: (name, labels, axis, title): the paper's figures redrawn with exact J.
FIGURE_GROUPS = (
    ("fig3", ("gpomdp_H", "ugpomdp", "alpha_ugpomdp_0.5"), "iterations",
     "GPOMDP vs UGPOMDP vs 0.5-UGPOMDP (cf. Fig. 3)"),
    ("fig4", ("ugpomdp", "alpha_ugpomdp_0.25", "alpha_ugpomdp_0.5", "alpha_ugpomdp_0.75"),
     "iterations", "α-UGPOMDP, α = 0, 0.25, 0.5, 0.75 (cf. Fig. 4)"),
    ("fig5", ("ugpomdp", "rpg", "qpgt"), "iterations", "UGPOMDP vs RPG vs Q-PGT (cf. Figs. 5, 10)"),
    ("fig9", ("gpomdp_H", "ugpomdp"), "interactions",
     "GPOMDP vs UGPOMDP per environment interaction (cf. Fig. 9)"),
    ("fig11", ("gpomdp_2H", "ugpomdp"), "iterations",
     "GPOMDP with H = 2/(1-γ) vs UGPOMDP (cf. Fig. 11)"),
    ("fig12", ("gpomdp_2H", "ugpomdp"), "interactions",
     "GPOMDP with H = 2/(1-γ) vs UGPOMDP per interaction (cf. Fig. 12)"),
)


def write_text(path, text: str) -> Path:
    from tabular_mdps.io import atomic_write

    data = text.encode("utf-8")
    atomic_write(path, lambda fh: fh.write(data))
    return Path(path)


def _fmt(x) -> str:
    x = float(x)
    return "nan" if np.isnan(x) else f"{x:.17g}"


def instance_curves(inst, runs: dict, labels, grid_points: int) -> dict:
    """Curves of one instance against iterations and against a common interaction grid."""
    labels = [lab for lab in labels if lab in runs]
    x_max = max(float(runs[lab][1][:, -1].min()) for lab in labels)
    grid = np.linspace(0.0, x_max, grid_points)
    it = {lab: curves.iteration_curves(runs[lab][0]) for lab in labels}
    ia = {lab: curves.interaction_curves(runs[lab][0], runs[lab][1], grid) for lab in labels}
    K = next(iter(runs.values()))[0].shape[1] - 1
    return {"labels": labels, "iterations": np.arange(K + 1), "grid": grid, "by_iteration": it,
            "by_interaction": ia}


def write_curve_data(folder: Path, inst, c: dict) -> list[Path]:
    """``curves_<instance>.npz`` and two csv files (long format) for one instance."""
    stem = "curves_" + inst.key.replace("@", "_")
    arrays = {"iterations": c["iterations"], "interaction_grid": c["grid"],
              "labels": np.array(c["labels"]), "J0": np.float64(inst.J0),
              "J_star": np.float64(inst.J_star), "eta": np.float64(inst.eta)}
    for lab in c["labels"]:
        arrays[f"{lab}__eta"] = np.float64(inst.eta_for(lab))
        for key, src in (("iter", c["by_iteration"]), ("inter", c["by_interaction"])):
            for q in ("mean", "low", "high"):
                arrays[f"{lab}__{key}_{q}"] = src[lab][q]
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


def write_figures(folder: Path, instances, all_curves: dict, protocol, formats=("png",)) -> list[Path]:
    """One figure per group of :data:`FIGURE_GROUPS` and γ; returns the files written."""
    from figures.learning_curves import learning_curves_figure
    from figures.output import write_figure

    display = {e.label: e.display for e in protocol.estimators}
    written = []
    for gamma in protocol.gammas:
        insts = [i for i in instances if i.gamma == gamma and i.key in all_curves]
        for name, labels, axis, title in FIGURE_GROUPS:
            panels = []
            for inst in insts:
                c = all_curves[inst.key]
                labs = [lab for lab in labels if lab in c["labels"]]
                if not labs:
                    continue
                src = c["by_iteration"] if axis == "iterations" else c["by_interaction"]
                x = c["iterations"] if axis == "iterations" else c["grid"]
                panels.append({"title": f"{inst.name}, γ = {gamma:g}", "x": x,
                               "curves": {lab: src[lab] for lab in labs}, "J_star": inst.J_star})
            if not panels:
                continue
            fig = learning_curves_figure(
                panels, labels, display,
                xlabel="iteration k" if axis == "iterations" else "transitions sampled",
                title=f"{title}\nexact J, mean and 95 % band over {protocol.runs} runs")
            written += write_figure(fig, folder, f"learning_{name}_g{gamma:g}", formats=formats,
                                    dpi=110)
    return written
