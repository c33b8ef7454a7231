"""File I/O of rewards on transitions R(s, a, s') and the Gymnasium tables shipped as package data."""

from __future__ import annotations

import hashlib
import json
import subprocess
import sys
from importlib import resources

import numpy as np
import pytest

from tabular_mdps import (GYM_TABLES, FiniteMDP, MDPFileError, gym_table, gym_table_provenance,
                          load_mdp, random_mdp, save_mdp)


def _transition_mdp(sparse: bool, seed: int = 0) -> FiniteMDP:
    rng = np.random.default_rng(seed)
    m = random_mdp(5, 3, gamma=0.9, branching=2, rng=rng)
    R = rng.standard_normal((5, 3, 5)) / 3.0              # not representable in few digits
    m = m.with_rewards(R)
    return m.to_sparse() if sparse else m


def _dense_R(m):
    return m.R.toarray().reshape(m.n_states, m.n_actions, m.n_states) if m.is_sparse else m.R


@pytest.mark.parametrize("suffix", [".npz", ".json"])
@pytest.mark.parametrize("sparse", [False, True])
def test_transition_rewards_round_trip_exactly(tmp_path, suffix, sparse):
    m = _transition_mdp(sparse)
    f = tmp_path / f"m{suffix}"
    save_mdp(m, f)
    back = load_mdp(f)
    assert back.has_transition_rewards and back.is_sparse == sparse
    # exact: .npz stores float64 bytes, .json 17 significant digits (repr) -- bit for bit
    np.testing.assert_array_equal(_dense_R(back), _dense_R(m))
    np.testing.assert_array_equal(back.r, m.r)
    np.testing.assert_array_equal(back.r2, m.r2)
    if sparse:                                            # the layout: r_data aligned with P_data
        with np.load(f) if suffix == ".npz" else open(f) as fh:
            keys = set(fh.files) if suffix == ".npz" else set(json.load(fh))
        assert "r_data" in keys and "r" not in keys


def test_pair_reward_files_are_written_as_before(tmp_path):
    m = random_mdp(3, 2, rng=1)
    save_mdp(m, tmp_path / "m.npz")
    with np.load(tmp_path / "m.npz") as z:
        assert z["r"].shape == (3, 2) and "r_data" not in z.files
    assert not load_mdp(tmp_path / "m.npz").has_transition_rewards


def _write_npz(path, **arrays):
    np.savez(path, **arrays)


def test_bad_transition_reward_files_are_named_in_one_line(tmp_path):
    m = _transition_mdp(True)
    Pm = m.P_matrix
    base = {"P_data": Pm.data, "P_indices": Pm.indices, "P_indptr": Pm.indptr,
            "P_shape": np.array(Pm.shape), "rho": m.rho, "gamma": np.array(0.9)}
    cases = [({"r_data": m.R.data, "r": m.r}, "has both 'r' and 'r_data'"),
             ({"r_data": m.R.data[:-1]}, r"'r_data' has shape \(\d+,\), expected \(\d+,\)")]
    for extra, msg in cases:
        f = tmp_path / "bad.npz"
        _write_npz(f, **base, **extra)
        with pytest.raises(MDPFileError, match=msg):
            load_mdp(f)
    f = tmp_path / "dense.npz"
    _write_npz(f, P=m.to_dense().P, r_data=m.R.data, rho=m.rho, gamma=np.array(0.9))
    with pytest.raises(MDPFileError, match="'r_data' .* needs a sparse P"):
        load_mdp(f)
    idx, dat = Pm.indices.copy(), Pm.data.copy()
    for r in range(Pm.shape[0]):                 # reverse the column order inside each row
        sl = slice(Pm.indptr[r], Pm.indptr[r + 1])
        idx[sl], dat[sl] = idx[sl][::-1].copy(), dat[sl][::-1].copy()
    f = tmp_path / "unsorted.npz"
    _write_npz(f, **{**base, "P_indices": idx, "P_data": dat}, r_data=m.R.data)
    with pytest.raises(MDPFileError, match="canonical CSR"):
        load_mdp(f)


def test_cli_exact_reads_transition_rewards(tmp_path):
    """``upg-theory exact --mdp f.npz`` takes the (S, A, S) shape and reports J of r = E[R]."""
    m = _transition_mdp(False)
    f = tmp_path / "m.npz"
    save_mdp(m, f)
    out = subprocess.run([sys.executable, "-m", "upg_theory.cli", "exact", "--mdp", str(f),
                          "--json"], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    J = json.loads(out.stdout)["J"]
    from tabular_mdps import evaluate, uniform_policy
    # the same exact solve on the pair-reward MDP of r = E[R | s, a]: rounding of a 5x5 solve
    # (cond <= 19) on values ~1 is ~1e-15, and JSON round-trips floats exactly; 1e-12
    ref = evaluate(m.with_rewards(m.r), uniform_policy(5, 3)).J
    assert abs(J - ref) <= 1e-12


# ---------------------------------------------------------------------- package data
@pytest.mark.parametrize("name", list(GYM_TABLES))
def test_shipped_gym_table_matches_its_provenance(name):
    rec = gym_table_provenance(name)
    env_id, kwargs, fname, gamma = GYM_TABLES[name]
    assert (rec["env_id"], rec["kwargs"], rec["file"], rec["gamma"]) == (env_id, kwargs, fname, gamma)
    assert rec["time_limit"]["handling"] == "ignore" and rec["gymnasium_version"]
    data = resources.files("tabular_mdps").joinpath("data", fname).read_bytes()
    assert hashlib.sha256(data).hexdigest() == rec["sha256"]
    m = gym_table(name)
    assert m.has_transition_rewards and m.gamma == gamma and not m.is_sparse
    assert m.n_states == rec["n_env_states"] + 1 and rec["sink"] == m.n_states - 1
    np.testing.assert_array_equal(m.P[-1, :, -1], 1.0)            # the sink: absorbing, r = 0
    np.testing.assert_array_equal(m.R[-1], 0.0)
    assert gym_table(name, gamma=0.5).gamma == 0.5


def test_gym_tables_load_without_gymnasium():
    code = ("import sys; sys.modules['gymnasium'] = None\n"
            "from tabular_mdps.classic import gym_table\n"
            "print(gym_table('Taxi-v4').n_states)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0 and out.stdout.strip() == "501", out.stderr


def test_unknown_gym_table_is_named():
    with pytest.raises(ValueError, match=r"no shipped table 'Taxi-v9', expected one of FrozenLake-v1"):
        gym_table("Taxi-v9")


@pytest.mark.parametrize("name", list(GYM_TABLES))
def test_shipped_gym_table_equals_a_fresh_import(name):
    gym = pytest.importorskip("gymnasium", reason="rebuilding the tables needs the gymnasium extra")
    from tabular_mdps.gym_tables import build_gym_table

    rec = gym_table_provenance(name)
    if rec["env_id"] not in gym.registry:
        pytest.skip(f"gymnasium {gym.__version__} has no {rec['env_id']} "
                    f"(the table was built with {rec['gymnasium_version']})")
    imp, fresh = build_gym_table(name)
    shipped = gym_table(name)
    new = imp.mdp.to_dense()
    # bit for bit: the table is the environment's, stored as float64
    np.testing.assert_array_equal(new.P, shipped.P)
    np.testing.assert_array_equal(new.R, shipped.R)
    np.testing.assert_array_equal(new.rho, shipped.rho)
    assert new.gamma == shipped.gamma
    for key in ("env_id", "kwargs", "time_limit", "n_env_states", "sink"):
        assert fresh[key] == rec[key]
