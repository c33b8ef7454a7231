"""`upg-theory figures` options: heatmap axis ranges, the E[H] convention, --list."""

from __future__ import annotations

import numpy as np
import pytest

from upg_theory import bounds
from upg_theory.cli import main


def test_heatmap_axes_follow_the_requested_ranges(tmp_path):
    code = main(["figures", "--out", str(tmp_path), "--only", "fig1", "--formats", "png", "--grid", "5",
                 "--alpha-range", "0.2", "0.6", "--gamma-range", "0.5", "0.8"])
    assert code == 0
    with np.load(tmp_path / "fig1.npz", allow_pickle=False) as d:
        # [low, high) for alpha, [low, high] for gamma, as documented
        assert np.allclose(d["alphas"], [0.2, 0.28, 0.36, 0.44, 0.52], rtol=0, atol=1e-15)
        assert np.allclose(d["gammas"], [0.5, 0.575, 0.65, 0.725, 0.8], rtol=0, atol=1e-15)


def test_sampled_convention_uses_the_true_expected_length(tmp_path):
    code = main(["figures", "--out", str(tmp_path), "--only", "fig7", "--formats", "png", "--grid", "4",
                 "--eh-convention", "sampled"])
    assert code == 0
    with np.load(tmp_path / "fig7_sampled.npz", allow_pickle=False) as d:
        a, g, v = d["alphas"], d["gammas"], d["values"]
    i, j = 2, 1
    # nu of alpha-QPGT (eq. 29, printed f2) times E[H1 + H2 - 1] = 1/(1-g) + 1/(1-g^(1-a)) - 1,
    # written out here independently of the package
    x, gam, al = g[i] ** a[j], g[i], a[j]
    f2 = ((1 - gam) - 2 * (x - gam)) / ((1 - gam) * (1 - x) ** 2) + x * (x - gam) / ((1 - x) ** 2 * (1 - gam * x))
    expect = f2 / (1 - gam) ** 2 * (1 / (1 - gam) + 1 / (1 - gam ** (1 - al)) - 1)
    # the printed f2 cancels (1-x)^-2 terms: ~1e-12 relative at these moderate (alpha, gamma)
    assert v[i, j] == pytest.approx(expect, rel=1e-9)
    # the package's stable forms (~3 ulp each, see test_bounds) multiplied: 1e-12 allows for a
    # different evaluation order inside the figure code
    assert v[i, j] == pytest.approx(float(bounds.nu("alpha_qpgt", gam, alpha=al))
                                    * float(bounds.expected_horizon("alpha_qpgt", gam, alpha=al,
                                                                    convention="sampled")), rel=1e-12)


@pytest.mark.parametrize("argv", [["--gamma-range", "0.9", "1.0"], ["--alpha-range", "0.5", "0.2"],
                                  ["--alpha-range", "-0.1", "0.5"]])
def test_bad_ranges_give_one_line_and_exit_2(tmp_path, capsys, argv):
    out = tmp_path / "out"
    code = main(["figures", "--out", str(out), "--only", "fig1"] + argv)
    err = capsys.readouterr().err
    assert code == 2 and len(err.strip().splitlines()) == 1 and "range" in err
    assert not out.exists()


def test_list_prints_every_figure_name(capsys):
    assert main(["figures", "--list"]) == 0
    names = capsys.readouterr().out.split()
    assert names == ["fig1", "fig2", "fig6", "fig7", "tightness", "bias", "mc_convergence", "mse_budget"]
