"""Figure generators: the paper's heat maps (Figs. 1, 2, 6, 7) and atomic output writers."""

from .heatmaps import (
    DEFAULT_N,
    KINDS,
    MARKED_GAMMAS,
    PAPER_FIGURES,
    HeatmapGrid,
    PaperFigure,
    argmin_alpha,
    default_alphas,
    default_gammas,
    generate_paper_figures,
    heatmap_figure,
    heatmap_grid,
    heatmap_values,
)
from .exact_figures import (EXACT_FIGURES, BiasData, ExactFigure, FigureData, MCConvergenceData,
                            MSEBudgetData, TightnessData, bias_data, bias_figure, default_mdp,
                            default_policy, mc_convergence_data, mc_convergence_figure,
                            mse_budget_data, mse_budget_figure, tightness_data, tightness_figure)
from .output import OutputDirectoryError, write_csv, write_data, write_figure
from .runner import figure_names, run_figures, supported_formats

__all__ = [
    "DEFAULT_N",
    "KINDS",
    "MARKED_GAMMAS",
    "PAPER_FIGURES",
    "HeatmapGrid",
    "PaperFigure",
    "argmin_alpha",
    "default_alphas",
    "default_gammas",
    "generate_paper_figures",
    "heatmap_figure",
    "heatmap_grid",
    "heatmap_values",
    "OutputDirectoryError",
    "write_csv",
    "write_data",
    "write_figure",
    "EXACT_FIGURES", "ExactFigure", "FigureData", "TightnessData", "BiasData", "MCConvergenceData",
    "MSEBudgetData", "default_mdp", "default_policy", "tightness_data", "tightness_figure",
    "bias_data", "bias_figure", "mc_convergence_data", "mc_convergence_figure", "mse_budget_data",
    "mse_budget_figure", "run_figures", "figure_names", "supported_formats",
]
