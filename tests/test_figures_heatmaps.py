"""Tests of the heat-map generators (Figs. 1, 2, 6, 7) and of the atomic output writers.

Expected values are computed independently: the printed eqs. (30), (31) are transcribed again and
evaluated in mpmath; minimisers are recomputed with scipy's bounded Brent search on a float
transcription of the printed formulas.
"""

from __future__ import annotations

import math

import mpmath as mp
import numpy as np
import pytest
from scipy.optimize import minimize_scalar

import figures
from figures import heatmaps, output

# ----------------------------------------------------------------------------------------
# independent transcriptions
# ----------------------------------------------------------------------------------------


def mp_f1(x, g):
    """Eq. (30) as printed."""
    return (((1 - x) ** 2 - (1 - x) * (x - g) - (x - g) ** 2) / ((1 - g) ** 2 * (1 - x) ** 3)
            + x * (x - g) * ((1 - x) + (1 - g * x)) / ((1 - x) ** 3 * (1 - g * x) ** 2))


def mp_f2(x, g):
    """Eq. (31) as printed."""
    return ((1 - g) - 2 * (x - g)) / ((1 - g) * (1 - x) ** 2) + x * (x - g) / ((1 - x) ** 2 * (1 - g * x))


def mp_expected(kind, g, a, convention="lemma"):
    """The plotted quantity at one cell, in mpmath (160 digits: the printed forms cancel ~1e10 here)."""
    with mp.workdps(160):
        G, A = mp.mpf(g), mp.mpf(a)
        X = G**A
        if X == 1:  # alpha = 0: limits x -> 1, (1-g)/2 (6/(1-g)^4 - 4/(1-g)^3), (1-g)(2/(1-g)^3 - 1/(1-g)^2)
            F1 = (1 - G) / 2 * (6 / (1 - G) ** 4 - 4 / (1 - G) ** 3)
            F2 = (1 - G) * (2 / (1 - G) ** 3 - 1 / (1 - G) ** 2)
        else:
            F1, F2 = mp_f1(X, G), mp_f2(X, G)
        EH = 1 / (1 - G ** (1 - A))  # Lemma 2
        if convention == "sampled" and kind == "fig7":
            EH = 1 / (1 - G) + 1 / (1 - G ** (1 - A)) - 1  # Algorithm 7: E[H1 + H2 - 1]
        return {"fig1": F1, "fig2": F1 * EH, "fig6": F2 / (1 - G) ** 2, "fig7": F2 / (1 - G) ** 2 * EH}[kind]


def float_objective(kind, g):
    """nu E[H] (Lemma 2) from the printed formulas with plain floats; well conditioned for alpha >= 0.05."""
    def fun(a):
        x = g**a
        if kind == "fig2":
            f = (((1 - x) ** 2 - (1 - x) * (x - g) - (x - g) ** 2) / ((1 - g) ** 2 * (1 - x) ** 3)
                 + x * (x - g) * ((1 - x) + (1 - g * x)) / ((1 - x) ** 3 * (1 - g * x) ** 2))
        else:
            f = (((1 - g) - 2 * (x - g)) / ((1 - g) * (1 - x) ** 2) + x * (x - g) / ((1 - x) ** 2 * (1 - g * x))) \
                / (1 - g) ** 2
        return f / (1 - g ** (1 - a))
    return fun


SMALL_ALPHAS = np.linspace(0.0, 1.0, 31)[:-1]
SMALL_GAMMAS = np.linspace(0.9, 0.999, 25)


@pytest.fixture(scope="module")
def small_grids():
    return {k: heatmaps.heatmap_grid(k, alphas=SMALL_ALPHAS, gammas=SMALL_GAMMAS) for k in heatmaps.KINDS}


# ----------------------------------------------------------------------------------------
# grid values
# ----------------------------------------------------------------------------------------
@pytest.mark.parametrize("kind", heatmaps.KINDS)
@pytest.mark.parametrize("convention", ["lemma", "sampled"])
def test_grid_values_equal_printed_closed_forms_at_sampled_cells(kind, convention):
    grid = heatmaps.heatmap_grid(kind, eh_convention=convention)  # default 200 x 200 grid
    rng = np.random.default_rng(10)
    cells = [(0, 0), (grid.gammas.size - 1, 0), (grid.gammas.size - 1, grid.alphas.size - 1)]
    cells += [(int(i), int(j)) for i, j in zip(rng.integers(0, grid.gammas.size, 12),
                                               rng.integers(0, grid.alphas.size, 12))]
    for i, j in cells:
        ref = mp_expected(kind, float(grid.gammas[i]), float(grid.alphas[j]), convention)
        # stable forms: ~3 ulp each for nu and E[H]; 1e-13 allows the product and libm slack
        assert abs(grid.values[i, j] / float(ref) - 1) < 1e-13, (kind, i, j)


def test_default_axes_follow_the_paper():
    grid = heatmaps.heatmap_grid("fig1")
    assert grid.alphas[0] == 0.0 and grid.alphas[-1] < 1.0
    assert grid.gammas[0] == 0.9 and grid.gammas[-1] == 0.999
    assert grid.values.shape == (grid.gammas.size, grid.alphas.size) == (heatmaps.DEFAULT_N, heatmaps.DEFAULT_N)


@pytest.mark.parametrize("kind", heatmaps.KINDS)
def test_grid_is_finite_on_alpha_zero_column_and_gamma_0999_row(kind):
    grid = heatmaps.heatmap_grid(kind, eh_convention="sampled")
    assert np.all(np.isfinite(grid.values)) and np.all(grid.values > 0)
    assert grid.alphas[0] == 0.0 and grid.gammas[-1] == 0.999
    # the alpha = 0 column is the continuous extension (nothing special-cased to a wrong value)
    ref = mp_expected(kind, 0.999, 0.0, "sampled")
    assert abs(grid.values[-1, 0] / float(ref) - 1) < 1e-13


def test_grid_titles_name_the_equations(small_grids):
    for kind, eqs in (("fig1", "(30)"), ("fig2", "(50)"), ("fig6", "(31)"), ("fig7", "(50)")):
        assert eqs in small_grids[kind].title and kind[-1] in small_grids[kind].title
    assert small_grids["fig1"].argmin_alpha is None and small_grids["fig6"].argmin_alpha is None


# ----------------------------------------------------------------------------------------
# argmin curve
# ----------------------------------------------------------------------------------------
@pytest.mark.parametrize("g", [0.9, 0.93, 0.95, 0.97, 0.99, 0.995, 0.999])
def test_fig2_argmin_alpha_equals_fine_one_dimensional_search(g):
    fun = float_objective("fig2", g)
    dense = np.linspace(0.05, 0.995, 20001)
    vals = np.array([fun(a) for a in dense])
    k = int(np.argmin(vals))
    assert 0 < k < dense.size - 1  # interior minimum, far from the ill-conditioned alpha -> 0 end
    ref = minimize_scalar(fun, bounds=(dense[k - 1], dense[k + 1]), method="bounded",
                          options={"xatol": 1e-11})
    a_star, v_star = heatmaps.argmin_alpha("fig2", np.array([g]))
    # the objective is flat to rounding within ~1e-8 of the minimiser: compare alpha at 1e-6 and
    # the minimum value at 1e-12 (the printed float form loses ~1e-13 here)
    assert abs(a_star[0] - ref.x) < 1e-6
    assert abs(v_star[0] / ref.fun - 1) < 1e-12
    # global over [0, 1): the value at alpha = 0 (exact limit) is larger
    assert v_star[0] < float(mp_expected("fig2", g, 0.0))


def test_fig7_argmin_alpha_is_zero_for_every_gamma(small_grids):
    grid = small_grids["fig7"]
    np.testing.assert_array_equal(grid.argmin_alpha, 0.0)
    # rtol = atol = 0: at alpha = 0 the stored minimum is the grid value itself, bit for bit
    np.testing.assert_allclose(grid.argmin_value, grid.values[:, 0], rtol=0)


def test_argmin_curve_is_stored_on_the_grid_and_refines_beyond_it(small_grids):
    grid = small_grids["fig2"]
    assert grid.argmin_alpha.shape == grid.gammas.shape
    # refined minimum is no worse than any grid cell, and lies off the coarse grid
    assert np.all(grid.argmin_value <= grid.values.min(axis=1))
    assert not np.any(np.isin(grid.argmin_alpha, grid.alphas))


# ----------------------------------------------------------------------------------------
# the paper's prose about the figures (cheap numerical checks; the full audit is elsewhere)
# ----------------------------------------------------------------------------------------
def _fig2_at(g, alphas):
    return heatmaps.heatmap_values("fig2", np.asarray(alphas, dtype=float), np.array([g]))[0]


def test_fig2_gamma_095_alpha_075_is_worse_than_0_025_05_contrary_to_section5():
    # Section 5: "alpha = 0.75 leads to better sample complexity than alpha = 0, 0.25, or 0.5 with
    # gamma = 0.95 (white line in Fig. 2)".  The paper's own nu E[H] says the opposite.
    v = _fig2_at(0.95, [0.0, 0.25, 0.5, 0.75])
    assert v[3] > 1.5 * max(v[:3])


def test_fig2_gamma_099_alpha_075_is_worse_than_0_025_05_as_section5_says():
    v = _fig2_at(0.99, [0.0, 0.25, 0.5, 0.75])
    assert v[3] > max(v[:3])


def test_fig2_minimiser_is_nearly_constant_in_gamma():
    # "the optimal alpha is between 0 and 1 and it varies w.r.t. gamma": it does, but only from
    # ~0.229 (gamma = 0.9) to ~0.236 (gamma = 0.999).
    a_star, _ = heatmaps.argmin_alpha("fig2", np.linspace(0.9, 0.999, 50))
    assert np.all((a_star > 0.22) & (a_star < 0.24))
    assert np.all(np.diff(a_star) > 0)


def test_fig7_increases_in_alpha_for_every_gamma_as_remark10_says():
    grid = heatmaps.heatmap_grid("fig7", gammas=np.linspace(0.0, 0.999, 100)[1:])
    assert np.all(np.diff(grid.values, axis=1) > 0)


def test_fig7_with_sampled_horizon_is_not_increasing_in_alpha():
    # With the true expected number of visited pairs, E[H1 + H2 - 1], the minimiser is interior.
    grid = heatmaps.heatmap_grid("fig7", alphas=SMALL_ALPHAS, gammas=SMALL_GAMMAS, eh_convention="sampled")
    assert np.all(grid.argmin_alpha > 0.2) and np.all(grid.argmin_alpha < 0.3)
    assert np.all(grid.values[:, 0] > grid.argmin_value)


def test_fig1_alpha_variation_tends_to_factor_three_not_one():
    # Section 4.2: as gamma -> 1 "changing alpha will not have impact".  On a log scale the rows do
    # look flat, but nu(alpha=0)/nu(alpha->1) = f1(1)/f1(gamma) = 1 + 2 gamma -> 3.
    g = 0.999
    v = heatmaps.heatmap_values("fig1", np.array([0.0, 1 - 1e-9]), np.array([g]))[0]
    assert math.isclose(v[0] / v[1], 1 + 2 * g, rel_tol=1e-6)  # alpha = 1 - 1e-9 vs 1: ~1e-9 effect


# ----------------------------------------------------------------------------------------
# figures
# ----------------------------------------------------------------------------------------
@pytest.mark.parametrize("kind", heatmaps.KINDS)
def test_every_figure_renders_to_png_and_pdf(kind, small_grids, tmp_path):
    fig = heatmaps.heatmap_figure(small_grids[kind])
    paths = output.write_figure(fig, tmp_path, kind)
    assert [p.name for p in paths] == [f"{kind}.png", f"{kind}.pdf"]
    png, pdf = (p.read_bytes() for p in paths)
    assert png.startswith(b"\x89PNG\r\n\x1a\n") and len(png) > 10_000
    assert pdf.startswith(b"%PDF") and len(pdf) > 5_000
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted([f"{kind}.png", f"{kind}.pdf"])  # no temp left


def test_figure_has_log_colourbar_marked_rows_and_argmin_curve(small_grids):
    from matplotlib.colors import LogNorm, to_rgba

    fig = heatmaps.heatmap_figure(small_grids["fig2"])
    ax, cax = fig.axes[0], fig.axes[1]
    assert isinstance(ax.collections[0].norm, LogNorm)
    assert "nu" in cax.get_ylabel()
    assert ax.get_xlabel() == r"$\alpha$" and ax.get_ylabel() == r"$\gamma$"
    colours = {tuple(line.get_color()) if not isinstance(line.get_color(), str) else to_rgba(line.get_color())
               for line in ax.lines}
    assert to_rgba("white") in colours and to_rgba("red") in colours and to_rgba("orange") in colours
    hlines = {round(float(line.get_ydata()[0]), 6) for line in ax.lines
              if line.get_color() in ("white", "red")}
    assert hlines == {0.95, 0.99}
    assert "(50)" in ax.get_title()
    fig1 = heatmaps.heatmap_figure(small_grids["fig1"])
    assert len(fig1.axes[0].lines) == 2  # no argmin curve on a variance map


def test_heatmap_figure_rejects_degenerate_grid():
    grid = heatmaps.heatmap_grid("fig1", alphas=[0.0], gammas=[0.9, 0.95])
    with pytest.raises(ValueError, match="at least 2"):
        heatmaps.heatmap_figure(grid)


def test_paper_figure_registry_generates_files(tmp_path):
    assert set(figures.PAPER_FIGURES) == {"fig1", "fig2", "fig6", "fig7"}
    paths = figures.generate_paper_figures(tmp_path, names=["fig2"], n_alpha=12, n_gamma=10,
                                           eh_convention="sampled")
    assert sorted(p.name for p in paths) == sorted(f"fig2_sampled.{e}" for e in ("png", "pdf", "npz", "csv"))
    with np.load(tmp_path / "fig2_sampled.npz", allow_pickle=False) as data:
        assert data["values"].shape == (10, 12) and data["argmin_alpha"].shape == (10,)
        table = np.loadtxt(tmp_path / "fig2_sampled.csv", delimiter=",", skiprows=1)
        assert table.shape == (120, 3)
        np.testing.assert_array_equal(table[:, 2], data["values"].ravel())  # %.17g round-trips
    with pytest.raises(ValueError, match="unknown figure"):
        figures.generate_paper_figures(tmp_path, names=["fig3"])


def test_bad_heatmap_arguments_raise():
    with pytest.raises(ValueError, match="kind"):
        heatmaps.heatmap_grid("fig3")
    with pytest.raises(ValueError, match="alphas"):
        heatmaps.heatmap_grid("fig1", alphas=[0.0, 1.0])
    with pytest.raises(ValueError, match="gammas"):
        heatmaps.heatmap_grid("fig1", gammas=[0.99, 0.95])
    with pytest.raises(ValueError, match="eh_convention"):
        heatmaps.heatmap_grid("fig2", eh_convention="paper")
    with pytest.raises(ValueError, match="fig2 and fig7"):
        heatmaps.argmin_alpha("fig1", [0.9])


# ----------------------------------------------------------------------------------------
# output writers
# ----------------------------------------------------------------------------------------
def test_unwritable_output_directory_raises_value_error_naming_it(tmp_path, small_grids):
    blocker = tmp_path / "not_a_dir"
    blocker.write_text("x")
    target = blocker / "sub"
    fig = heatmaps.heatmap_figure(small_grids["fig1"])
    for call in (lambda: output.write_figure(fig, target, "f"),
                 lambda: output.write_data(target, "d", a=np.arange(3)),
                 lambda: output.write_csv(target, "c", np.arange(3))):
        with pytest.raises(output.OutputDirectoryError) as err:
            call()
        assert isinstance(err.value, ValueError)
        msg = str(err.value)
        assert str(target) in msg and "\n" not in msg


def test_failed_write_leaves_no_partial_or_temp_file(tmp_path):
    class Exploding:
        class canvas:  # noqa: N801 - mimics Figure.canvas
            @staticmethod
            def get_supported_filetypes():
                return {"png": "PNG"}

        def savefig(self, fh, format, dpi):
            fh.write(b"partial")
            raise RuntimeError("disk full")

    (tmp_path / "old.png").write_bytes(b"previous complete file")
    with pytest.raises(RuntimeError, match="disk full"):
        output.write_figure(Exploding(), tmp_path, "old", formats=("png",))
    assert [p.name for p in tmp_path.iterdir()] == ["old.png"]
    assert (tmp_path / "old.png").read_bytes() == b"previous complete file"  # untouched


def test_write_data_and_csv_round_trip(tmp_path):
    a = np.linspace(0, 1, 7)
    b = np.arange(12.0).reshape(3, 4) / 3
    [npz] = output.write_data(tmp_path, "d", a=a, b=b)
    with np.load(npz, allow_pickle=False) as data:
        np.testing.assert_array_equal(data["a"], a)
        np.testing.assert_array_equal(data["b"], b)
    [csv] = output.write_csv(tmp_path, "t", b, header=["w", "x", "y", "z"])
    assert csv.read_text().splitlines()[0] == "w,x,y,z"
    np.testing.assert_array_equal(np.loadtxt(csv, delimiter=",", skiprows=1), b)
    [csv1] = output.write_csv(tmp_path, "one", a)
    np.testing.assert_array_equal(np.loadtxt(csv1, delimiter=","), a)
    # the shortest text that round-trips: 0.03, not 0.029999999999999999 (%.17g)
    [csv2] = output.write_csv(tmp_path, "short", np.array([0.03, 1.0 / 3.0, 2.0, np.nan]))
    assert csv2.read_text().split() == ["0.03", "0.3333333333333333", "2.0", "nan"]
    with pytest.raises(ValueError, match="object dtype"):
        output.write_data(tmp_path, "bad", x=np.array([{}, 1], dtype=object))
    with pytest.raises(ValueError, match="header"):
        output.write_csv(tmp_path, "bad", b, header=["only_one"])
    with pytest.raises(ValueError, match="name"):
        output.write_csv(tmp_path, "../escape", a)
    with pytest.raises(ValueError, match="format"):
        output.write_figure(heatmaps.heatmap_figure(heatmaps.heatmap_grid("fig1", alphas=[0, .5], gammas=[.9, .95])),
                            tmp_path, "f", formats=("nonsense",))
    assert sorted(p.name for p in tmp_path.iterdir()) == ["d.npz", "one.csv", "short.csv", "t.csv"]


# ----------------------------------------------------------------------------------------
# legibility: contour labels inside the frame, the arg-min curve visible
# ----------------------------------------------------------------------------------------
PAPER_ALPHAS = heatmaps.default_alphas(60)
PAPER_GAMMAS = heatmaps.default_gammas(60)


@pytest.mark.parametrize("kind", heatmaps.KINDS)
def test_contour_labels_lie_inside_the_axes(kind):
    grid = heatmaps.heatmap_grid(kind, alphas=PAPER_ALPHAS, gammas=PAPER_GAMMAS)
    fig = heatmaps.heatmap_figure(grid)
    fig.canvas.draw()
    renderer = fig.canvas.get_renderer()
    ax = fig.axes[0]
    frame = ax.get_window_extent(renderer)
    [cs] = [c for c in ax.collections if hasattr(c, "labelTexts")]
    labels = cs.labelTexts
    assert len(labels) >= 5  # of 8 levels: only lines hugging the frame may stay unlabelled
    for t in labels:
        box = t.get_window_extent(renderer)
        # the extent is measured by the renderer on the final layout; 0.5 px allows for rounding
        assert (box.x0 >= frame.x0 - 0.5 and box.x1 <= frame.x1 + 0.5
                and box.y0 >= frame.y0 - 0.5 and box.y1 <= frame.y1 + 0.5), (t.get_text(), box, frame)
    # the legend is below the axes, so neither the contour labels nor the data lie under it
    box = ax.get_legend().get_window_extent(renderer)
    assert box.y1 <= frame.y0 and not any(t.get_window_extent(renderer).overlaps(box)
                                          for t in labels)


def test_contour_labels_never_read_ten_point_zero():
    """The reported label '10.0×10³': the mantissa is rounded before the exponent is chosen."""
    assert heatmaps._sci_label(9.99e3) == "1×10⁴"
    assert heatmaps._sci_label(2.04e5) == "2×10⁵"
    assert heatmaps._sci_label(3.26e5) == "3.3×10⁵"
    for v in np.geomspace(1.0, 1e12, 997):
        mant = heatmaps._sci_label(v).split("×")[0]
        assert 1.0 <= float(mant) < 10.0, v


def test_contour_levels_are_round_numbers_inside_the_range():
    levels = heatmaps.round_levels(3.3e4, 1.2e14, 8)
    assert 2 <= len(levels) <= 8 and np.all((levels > 3.3e4) & (levels < 1.2e14))
    mantissas = levels / 10.0 ** np.floor(np.log10(levels))
    assert set(np.round(mantissas, 12)) <= {1.0, 2.0, 5.0}


def test_reference_lines_on_the_frame_are_not_drawn():
    """gamma = 0.99 at the top edge of a grid ending at 0.99 would hide under the frame."""
    grid = heatmaps.heatmap_grid("fig1", alphas=np.linspace(0, 0.9, 10),
                                 gammas=np.linspace(0.9, 0.99, 10))
    ax = heatmaps.heatmap_figure(grid).axes[0]
    drawn = [ln.get_ydata()[0] for ln in ax.get_lines() if ln.get_linestyle() == "--"]
    assert drawn == [0.95]


def _argmin_pixels(fig):
    """Pixels of the rendered figure in the arg-min colour, and the axes' pixel box (row 0 on top)."""
    from matplotlib.colors import to_rgb

    fig.canvas.draw()
    img = np.asarray(fig.canvas.buffer_rgba())[..., :3].astype(float) / 255.0
    # anti-aliasing blends edges; 0.12 per channel keeps the body of the curve and its markers only
    mask = np.all(np.abs(img - np.array(to_rgb(heatmaps.ARGMIN_COLOR))) < 0.12, axis=-1)
    box = fig.axes[0].get_window_extent(fig.canvas.get_renderer())
    return mask, box, img.shape[0]


def test_fig7_argmin_curve_on_the_alpha_zero_edge_is_visible():
    grid = heatmaps.heatmap_grid("fig7", alphas=PAPER_ALPHAS, gammas=PAPER_GAMMAS)
    assert np.all(grid.argmin_alpha == 0.0)  # the curve lies on the grid's edge (Remark 10)
    fig = heatmaps.heatmap_figure(grid)
    ax = fig.axes[0]
    [line] = [ln for ln in ax.lines if ln.get_color() == heatmaps.ARGMIN_COLOR]
    assert line.get_marker() not in (None, "", "None")
    assert line.get_zorder() > ax.spines["left"].get_zorder()
    mask, box, height = _argmin_pixels(fig)
    top, bottom = int(height - box.y1), int(height - box.y0)
    cols = np.flatnonzero(mask[top:bottom].any(axis=0))
    left = int(round(box.x0))
    # wholly inside the frame, clear of the spine (1 px wide at 100 dpi, plus 1 px anti-aliasing),
    # and at least 6 px wide in all (the diamonds)
    assert cols.min() >= left + 2 and cols.max() - cols.min() + 1 >= 6
    # and along most of the gamma range, not only at one marker (the black edges of the markers
    # interrupt the colour every ~50 px)
    x0 = int(round(ax.transData.transform((0.0, 0.9))[0]))
    rows = np.flatnonzero(mask[top:bottom, x0 - 3:x0 + 4].any(axis=1))
    assert rows.size >= 0.7 * (bottom - top)
