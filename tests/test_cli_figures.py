"""Tests of the figure runner and of ``upg-theory figures``: files written, validation, exit codes."""

from __future__ import annotations

import os

import numpy as np
import pytest

from figures import exact_figures as ef
from figures.runner import figure_names, run_figures
from upg_theory.cli import main
from upg_theory.errors import UserInputError

PAPER = ["fig1", "fig2", "fig6", "fig7"]
EXACT = ["tightness", "bias", "mc_convergence", "mse_budget"]


def listing(path):
    """Every entry of a folder, hidden temporary files included."""
    return sorted(os.listdir(path))


def test_figure_names_lists_paper_then_exact_figures():
    assert figure_names() == PAPER + EXACT


def test_run_figures_writes_exactly_the_files_it_returns(tmp_path):
    out = tmp_path / "figs"
    paths = run_figures(out, only="fig1,bias,mse_budget", grid=4)
    names = [p.name for p in paths]
    assert len(names) == len(set(names))
    assert listing(out) == sorted(names)  # nothing else, no temporary file left
    assert all(p.parent == out and p.stat().st_size > 0 for p in paths)
    assert {n.split(".")[0] for n in names} == {"fig1", "bias", "mse_budget"}
    for stem in ("bias", "mse_budget"):
        assert {f"{stem}.png", f"{stem}.pdf", f"{stem}.npz"} <= set(names)


def test_run_figures_data_file_holds_the_plotted_arrays(tmp_path):
    [_, npz] = run_figures(tmp_path, only=["bias"], formats="png")
    expected = ef.bias_data()
    with np.load(npz, allow_pickle=False) as z:
        assert np.array_equal(z["horizon"], expected.horizon)
        assert np.array_equal(z["bias_gpomdp"], expected.bias_gpomdp)  # deterministic exact data
        assert str(z["title"]) == expected.title


def test_only_selects_a_subset_and_formats_are_respected(tmp_path):
    paths = run_figures(tmp_path, only="fig2", formats="svg", grid=3)
    assert sorted(p.name for p in paths) == ["fig2.csv", "fig2.npz", "fig2.svg"]
    assert listing(tmp_path) == ["fig2.csv", "fig2.npz", "fig2.svg"]


def test_run_figures_mc_uses_the_seed_and_a_given_mdp_file(tmp_path):
    from tabular_mdps import random_mdp, save_mdp

    mdp_file = tmp_path / "m.npz"
    save_mdp(random_mdp(4, 2, gamma=0.8, rng=11), mdp_file)
    a = run_figures(tmp_path / "a", only="mc_convergence", formats="png", mdp_path=mdp_file, seed=3)
    b = run_figures(tmp_path / "b", only="mc_convergence", formats="png", mdp_path=mdp_file, seed=3)
    with np.load(a[-1], allow_pickle=False) as za, np.load(b[-1], allow_pickle=False) as zb:
        assert np.array_equal(za["error"], zb["error"])
        assert int(za["seed"]) == 3
        assert "H=5" in str(za["labels"][-1])  # GPOMDP at round(1/(1 - 0.8)): the file's gamma


@pytest.mark.parametrize("kwargs, fragment", [
    ({"only": "fig1,nope"}, "unknown figure 'nope'"),
    ({"only": "fig1,,fig2"}, "empty entry"),
    ({"formats": "png,docx"}, "unknown format 'docx'"),
    ({"grid": 1}, "--grid is 1"),
    ({"grid": 2.5}, "--grid"),
    ({"seed": -1}, "--seed is -1"),
    ({"mdp_path": "/nonexistent/m.npz"}, "m.npz"),
])
def test_bad_arguments_raise_one_line_before_writing(tmp_path, kwargs, fragment):
    out = tmp_path / "out"
    # UserInputError, or MDPFileError for a bad --mdp: both ValueErrors, which the CLI reports
    with pytest.raises(ValueError) as info:
        run_figures(out, **{"only": "fig1", **kwargs})
    msg = str(info.value)
    assert fragment in msg and "\n" not in msg
    assert not out.exists()  # validated before the folder is created


def test_unknown_figure_message_lists_the_valid_names(tmp_path):
    with pytest.raises(UserInputError, match="valid figures: fig1, fig2, fig6, fig7, tightness"):
        run_figures(tmp_path, only="fig3")


def test_unwritable_out_raises_user_input_error(tmp_path):
    blocker = tmp_path / "a_file"
    blocker.write_text("x")
    with pytest.raises(ValueError) as info:
        run_figures(blocker / "sub", only="fig1", grid=3)
    assert "\n" not in str(info.value)
    assert listing(tmp_path) == ["a_file"]


# ----------------------------------------------------------------------------------------
# the command line
# ----------------------------------------------------------------------------------------
def test_cli_figures_writes_and_prints_the_paths(tmp_path, capsys):
    out = tmp_path / "cli"
    code = main(["figures", "--out", str(out), "--only", "fig6,bias", "--formats", "png",
                 "--grid", "3"])
    printed = capsys.readouterr().out.split()
    assert code == 0
    assert sorted(os.path.basename(p) for p in printed) == listing(out)
    assert set(listing(out)) == {"fig6.png", "fig6.npz", "fig6.csv", "bias.png", "bias.npz"}


def test_cli_unwritable_out_is_one_line_exit_2_and_leaves_nothing(tmp_path, capsys):
    blocker = tmp_path / "a_file"
    blocker.write_text("x")
    code = main(["figures", "--out", str(blocker / "out"), "--only", "fig1", "--grid", "3"])
    err = capsys.readouterr().err
    assert code == 2
    assert err.count("\n") == 1 and "Traceback" not in err and "not writable" in err
    assert listing(tmp_path) == ["a_file"]


@pytest.mark.parametrize("argv, fragment", [
    (["--only", "fig3"], "unknown figure 'fig3'"),
    (["--formats", "gif9"], "unknown format"),
    (["--grid", "1"], "--grid is 1"),
])
def test_cli_bad_figure_options_exit_2(tmp_path, capsys, argv, fragment):
    out = tmp_path / "o"
    code = main(["figures", "--out", str(out), *argv])
    err = capsys.readouterr().err
    assert code == 2
    assert err.count("\n") == 1 and fragment in err and "Traceback" not in err
    assert not out.exists()
