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
from .output import OutputDirectoryError, write_csv, write_data, write_figure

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
]
