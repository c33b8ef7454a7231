"""Bad input and faults of the environment: one line naming the problem, exit 2, nothing left behind.

Each test here feeds the command line a fault that used to end in a traceback, an unbounded read,
a MemoryError or files left behind.
"""

from __future__ import annotations

import errno
import json
import os
from pathlib import Path

import numpy as np
import pytest
import scipy.sparse as sp

import proofs_check
from tabular_mdps import FiniteMDP, MDPValidationError, evaluate, random_mdp, save_mdp
from tabular_mdps import SoftmaxPolicy
from tabular_mdps.model import REWARD_SCALE_MAX
from upg_theory.cli import main


def _run(capsys, argv):
    code = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return code, out, err


def _one_line(code, err, *needles):
    assert code == 2, err
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert "Traceback" not in err
    for n in needles:
        assert n in lines[0], lines[0]
    return lines[0]


@pytest.fixture()
def mdp_file(tmp_path):
    path = tmp_path / "m.npz"
    save_mdp(random_mdp(3, 2, gamma=0.8, rng=1), path)
    return path


def _json_mdp(path: Path, r_text: str = "[[1]]", P_text: str = "[[[1]]]") -> Path:
    path.write_text(f'{{"P": {P_text}, "r": {r_text}, "rho": [1], "gamma": 0.5}}')
    return path


# ------------------------------------------------------------------ unreadable / hostile files
def test_json_with_a_400_digit_integer_is_refused_naming_the_file(capsys, tmp_path):
    path = _json_mdp(tmp_path / "digits.json", r_text="[[" + "9" * 400 + "]]")
    code, _, err = _run(capsys, ["exact", "--mdp", path])
    _one_line(code, err, "digits.json", "400 digits")


def test_json_nested_1e5_deep_is_refused_naming_the_file(capsys, tmp_path):
    path = tmp_path / "deep.json"
    path.write_text("[" * 100_000 + "]" * 100_000)
    code, _, err = _run(capsys, ["exact", "--mdp", path])
    _one_line(code, err, "deep.json", "nested")


def test_an_endless_json_file_is_read_only_up_to_the_cap(capsys, tmp_path, monkeypatch):
    import tabular_mdps.io as io_mod

    if not Path("/dev/zero").exists():
        pytest.skip("no /dev/zero on this system: the endless-file case needs it")
    link = tmp_path / "zero.json"
    link.symlink_to("/dev/zero")
    reads = []
    real_open = open

    class Counting:
        def __init__(self, fh):
            self.fh = fh

        def read(self, n=-1):
            reads.append(n)
            return self.fh.read(n)

        def __enter__(self):
            return self

        def __exit__(self, *exc):
            self.fh.close()

    monkeypatch.setattr(io_mod, "open", lambda p, mode="r": Counting(real_open(p, mode)), raising=False)
    code, _, err = _run(capsys, ["exact", "--mdp", link])
    _one_line(code, err, "zero.json", "larger than")
    assert reads == [io_mod.MAX_JSON_BYTES + 1]   # one bounded read, not read() to the end


def test_dev_zero_as_an_npz_is_not_a_zip_archive(capsys, tmp_path):
    if not Path("/dev/zero").exists():
        pytest.skip("no /dev/zero on this system: the endless-file case needs it")
    link = tmp_path / "zero.npz"
    link.symlink_to("/dev/zero")
    code, _, err = _run(capsys, ["exact", "--mdp", link])
    _one_line(code, err, "zero.npz", "zip signature")


def test_random_bytes_in_an_npz_are_not_reported_as_pickled_data(capsys, tmp_path):
    path = tmp_path / "noise.npz"
    path.write_bytes(np.random.default_rng(0).bytes(4096))
    code, _, err = _run(capsys, ["exact", "--mdp", path])
    line = _one_line(code, err, "noise.npz", "zip signature")
    assert "pickle" not in line.lower()
    theta = tmp_path / "noise.npy"
    theta.write_bytes(np.random.default_rng(1).bytes(4096))
    mdp = tmp_path / "m.npz"
    save_mdp(random_mdp(2, 2, rng=0), mdp)
    code, _, err = _run(capsys, ["exact", "--mdp", mdp, "--theta", theta])
    line = _one_line(code, err, "noise.npy", "NumPy signature")
    assert "pickle" not in line.lower()


def test_an_npz_that_would_inflate_beyond_the_cap_is_refused_before_reading(capsys, tmp_path,
                                                                           monkeypatch):
    import tabular_mdps.io as io_mod

    path = tmp_path / "m.npz"
    save_mdp(random_mdp(20, 3, rng=0), path)   # P alone is 9.6 kB uncompressed
    monkeypatch.setattr(io_mod, "MAX_NPZ_BYTES", 4096)
    code, _, err = _run(capsys, ["exact", "--mdp", path])
    _one_line(code, err, "m.npz", "inflate")


def test_csr_indices_that_are_not_integers_are_rejected(capsys, tmp_path):
    path = tmp_path / "csr.json"
    path.write_text(json.dumps({"P_sparse": {"shape": [2, 2], "data": [1.0, 1.0],
                                             "indices": [0.7, 1], "indptr": [0, 1, 2]},
                                "r": [[1.0], [0.0]], "rho": [1.0, 0.0], "gamma": 0.5}))
    code, _, err = _run(capsys, ["exact", "--mdp", path])
    _one_line(code, err, "csr.json", "indices[0] is 0.7")


# ------------------------------------------------------------------ values the arithmetic cannot carry
@pytest.mark.parametrize("reward", [1e308, -1e308])
def test_rewards_of_1e308_are_refused_at_validation(capsys, tmp_path, reward):
    path = _json_mdp(tmp_path / "huge.json", r_text=f"[[{reward!r}]]")
    code, _, err = _run(capsys, ["exact", "--mdp", path])
    _one_line(code, err, "huge.json", "too large for float64", "rescale")
    with pytest.raises(MDPValidationError, match="too large"):
        FiniteMDP(np.ones((1, 1, 1)), np.full((1, 1, 1), reward), np.ones(1), 0.5)  # on transitions


def test_the_reward_scale_limit_is_sharp_and_accepted_mdps_give_finite_values():
    """Just below the limit the MDP is accepted and V, J stay finite; just above it is refused."""
    gamma = 0.9
    r_edge = np.sqrt(REWARD_SCALE_MAX) * (1 - gamma) ** 2
    P, rho = np.ones((1, 1, 1)), np.ones(1)
    ok = FiniteMDP(P, np.full((1, 1), r_edge * 0.99), rho, gamma)
    ev = evaluate(ok, SoftmaxPolicy(np.zeros((1, 1))))
    assert np.isfinite(ev.J) and np.all(np.isfinite(ev.V))
    with pytest.raises(MDPValidationError, match="too large"):
        FiniteMDP(P, np.full((1, 1), r_edge * 1.01), rho, gamma)


# ------------------------------------------------------------------ work that cannot finish
def test_moments_with_a_horizon_of_1e9_is_refused_with_its_memory_estimate(capsys, mdp_file):
    code, _, err = _run(capsys, ["moments", "--mdp", mdp_file, "--estimator", "gpomdp",
                                 "--horizon", "1000000000"])
    _one_line(code, err, "--horizon 1000000000", "GB")


def test_sample_with_n_1e20_is_refused_with_its_time_estimate(capsys, mdp_file):
    code, _, err = _run(capsys, ["sample", "--mdp", mdp_file, "--estimator", "ugpomdp", "--n", "1e20"])
    _one_line(code, err, "--n 100000000000000000000", "hours")


def test_sample_n_accepts_scientific_notation_for_whole_numbers(capsys, mdp_file):
    code, out, _ = _run(capsys, ["sample", "--mdp", mdp_file, "--estimator", "ugpomdp", "--n", "2e3",
                                 "--json"])
    assert code == 0 and json.loads(out)["n"] == 2000
    with pytest.raises(SystemExit) as exc:
        main(["sample", "--mdp", str(mdp_file), "--estimator", "ugpomdp", "--n", "2.5"])
    assert exc.value.code == 2


def test_figures_with_grid_100000_is_refused_and_creates_no_folder(capsys, tmp_path):
    out = tmp_path / "figs"
    code, _, err = _run(capsys, ["figures", "--grid", "100000", "--out", out])
    _one_line(code, err, "--grid 100000", "GB")
    assert not out.exists()


def test_verify_refuses_a_sparse_mdp_with_a_million_states_up_front(capsys, tmp_path):
    S = 10 ** 6
    P = sp.csr_matrix((np.ones(S), (np.arange(S) + 1) % S, np.arange(S + 1)), shape=(S, S))
    rho = np.zeros(S)
    rho[0] = 1.0
    path = tmp_path / "ring.npz"
    save_mdp(FiniteMDP(P, np.zeros((S, 1)), rho, 0.9), path)
    out = tmp_path / "report"
    code, _, err = _run(capsys, ["verify", "--quiet", "--mdp", path, "--out", out])
    _one_line(code, err, "ring.npz", "S=1000000", "GB")
    assert not out.exists()


# ------------------------------------------------------------------ outputs
@pytest.mark.parametrize("command", [["verify", "--quick", "--quiet"], ["figures", "--only", "fig1"]])
def test_an_empty_out_is_refused_and_nothing_is_written(capsys, tmp_path, monkeypatch, command):
    monkeypatch.chdir(tmp_path)
    code, _, err = _run(capsys, command + ["--out", ""])
    _one_line(code, err, "empty")
    assert os.listdir(tmp_path) == []


def test_an_unreachable_scheduler_leaves_nothing_behind(capsys, tmp_path, monkeypatch):
    distributed = pytest.importorskip("distributed", reason="dask[distributed] is an optional extra")

    def refuse(address, timeout=None):
        raise OSError(f"Timed out trying to connect to {address}")

    monkeypatch.setattr(distributed, "Client", refuse)
    out = tmp_path / "report"
    code, _, err = _run(capsys, ["verify", "--quick", "--quiet", "--scheduler", "tcp://192.0.2.1:8786",
                                 "--out", out])
    _one_line(code, err, "tcp://192.0.2.1:8786")
    assert not out.exists()


def test_proofs_checks_every_target_before_the_work_and_writes_nothing(capsys, tmp_path, monkeypatch):
    def never(*a, **k):
        raise AssertionError("the audit ran although an output target is bad")

    monkeypatch.setattr(proofs_check, "run_all", never)
    folder = tmp_path / "existing"
    folder.mkdir()
    code, _, err = _run(capsys, ["proofs", "--json", tmp_path / "ok.json", "--markdown", folder])
    _one_line(code, err, "--markdown", "existing", "folder")
    assert sorted(os.listdir(tmp_path)) == ["existing"] and os.listdir(folder) == []


def test_disk_full_names_the_path_and_leaves_no_temporary_file(capsys, tmp_path, monkeypatch):
    monkeypatch.setattr(proofs_check, "run_all", lambda *a, **k: [])

    def full(fd):
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

    monkeypatch.setattr(os, "fsync", full)
    target = tmp_path / "findings.json"
    code, _, err = _run(capsys, ["proofs", "--json", target])
    _one_line(code, err, str(target), os.strerror(errno.ENOSPC))
    assert os.listdir(tmp_path) == []


@pytest.mark.parametrize("command", [["sample", "--estimator", "ugpomdp", "--n", "10"],
                                     ["figures", "--only", "fig1"]])
def test_a_negative_seed_names_the_seed_option(capsys, tmp_path, mdp_file, command):
    extra = ["--mdp", mdp_file] if command[0] == "sample" else ["--out", tmp_path / "figs"]
    code, _, err = _run(capsys, command + extra + ["--seed", "-1"])
    _one_line(code, err, "--seed", "-1")
    assert not (tmp_path / "figs").exists()
