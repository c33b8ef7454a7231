"""MDP and parameter files: exact round trips, atomic writes, and one-line errors naming the file."""

from __future__ import annotations

import json
import os
import zipfile

import numpy as np
import pytest
import scipy.sparse as sp

import tabular_mdps.io as io_mod
from tabular_mdps import MDPFileError, load_mdp, load_theta, random_mdp, save_mdp, save_theta


def _assert_same_mdp(a, b):
    assert a.shape == b.shape and a.gamma == b.gamma and a.is_sparse == b.is_sparse
    np.testing.assert_array_equal(a.to_dense().P, b.to_dense().P)     # bit-exact round trip
    np.testing.assert_array_equal(a.r, b.r)
    np.testing.assert_array_equal(a.rho, b.rho)


def _one_line_error(fn, *args, match: str):
    with pytest.raises(MDPFileError, match=match) as exc:
        fn(*args)
    msg = str(exc.value)
    assert "\n" not in msg, msg
    return msg


def _write_npz(path, **arrays):
    with open(path, "wb") as fh:
        np.savez(fh, **arrays)


def _arrays(mdp):
    return dict(P=mdp.P, r=mdp.r, rho=mdp.rho, gamma=np.array(mdp.gamma))


# ------------------------------------------------------------------ round trips
@pytest.mark.parametrize("suffix", [".npz", ".json"])
@pytest.mark.parametrize("sparse", [False, True])
def test_save_then_load_reproduces_the_mdp_exactly(tmp_path, suffix, sparse):
    mdp = random_mdp(7, 3, gamma=0.97, branching=3, rng=4, sparse=sparse)
    path = tmp_path / f"m{suffix}"
    save_mdp(mdp, path)
    _assert_same_mdp(load_mdp(path), mdp)
    assert sorted(os.listdir(tmp_path)) == [path.name]          # no temporary file left behind


def test_json_format_has_the_documented_keys(tmp_path):
    mdp = random_mdp(3, 2, rng=0)
    save_mdp(mdp, tmp_path / "m.json")
    doc = json.loads((tmp_path / "m.json").read_text())
    assert set(doc) == {"P", "r", "rho", "gamma"}
    save_mdp(mdp.to_sparse(), tmp_path / "s.json")
    doc = json.loads((tmp_path / "s.json").read_text())
    assert set(doc) == {"P_sparse", "r", "rho", "gamma"}
    assert set(doc["P_sparse"]) == {"shape", "data", "indices", "indptr"}


def test_hand_written_json_is_accepted(tmp_path):
    path = tmp_path / "hand.json"
    path.write_text('{"P": [[[0.5, 0.5]], [[0, 1]]], "r": [[1], [0]], "rho": [1, 0], "gamma": 0.5}')
    mdp = load_mdp(path)
    assert mdp.shape == (2, 1) and mdp.gamma == 0.5
    np.testing.assert_array_equal(mdp.P[:, 0, :], [[0.5, 0.5], [0.0, 1.0]])


def test_save_is_atomic_an_interrupted_write_keeps_the_old_file(tmp_path, monkeypatch):
    path = tmp_path / "m.npz"
    old = random_mdp(3, 2, rng=0)
    save_mdp(old, path)
    before = path.read_bytes()

    def crash(fh, **arrays):
        fh.write(b"PK\x03\x04 partial")           # some bytes reach the temporary file, then...
        raise KeyboardInterrupt                   # ...the process is interrupted

    monkeypatch.setattr(io_mod.np, "savez_compressed", crash)
    with pytest.raises(KeyboardInterrupt):
        save_mdp(random_mdp(3, 2, rng=1), path)
    assert path.read_bytes() == before           # target untouched
    assert sorted(os.listdir(tmp_path)) == ["m.npz"]   # temporary file removed
    _assert_same_mdp(load_mdp(path), old)


# ------------------------------------------------------------------ .npz errors
def test_object_array_in_npz_is_refused_without_unpickling(tmp_path):
    path = tmp_path / "pickled.npz"
    mdp = random_mdp(2, 2, rng=0)
    arrays = _arrays(mdp)
    arrays["P"] = np.array([mdp.P, "payload"], dtype=object)
    _write_npz(path, **arrays)
    msg = _one_line_error(load_mdp, path, match=r"key 'P' is an object \(pickled\) array")
    assert str(path) in msg


def test_truncated_npz_is_reported_as_corrupt(tmp_path):
    path = tmp_path / "m.npz"
    save_mdp(random_mdp(20, 3, rng=0), path)
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])
    msg = _one_line_error(load_mdp, path, match=r"truncated or corrupt")
    assert msg.startswith(str(path) + ":")


def test_garbage_and_damaged_member_npz_are_reported(tmp_path):
    junk = tmp_path / "junk.npz"
    junk.write_bytes(b"this is not a zip archive at all")
    _one_line_error(load_mdp, junk, match=r"junk\.npz: not a readable \.npz archive")
    # a valid zip directory whose member data is damaged (CRC / inflate failure on read)
    path = tmp_path / "damaged.npz"
    save_mdp(random_mdp(30, 3, rng=0), path)
    with zipfile.ZipFile(path) as zf:
        info = zf.getinfo("P.npy")
    data = bytearray(path.read_bytes())
    start = info.header_offset + 30 + len(info.filename) + len(info.extra) + 40
    data[start:start + 64] = bytes(64)
    path.write_bytes(bytes(data))
    _one_line_error(load_mdp, path, match=r"damaged\.npz: key 'P' cannot be read")


def test_missing_keys_are_named(tmp_path):
    path = tmp_path / "partial.npz"
    mdp = random_mdp(2, 2, rng=0)
    _write_npz(path, P=mdp.P, r=mdp.r)
    _one_line_error(load_mdp, path, match=r"partial\.npz: missing key\(s\) rho, gamma \(found: P, r\)")
    _write_npz(path, P_data=np.ones(2), r=mdp.r, rho=mdp.rho, gamma=np.array(0.9))
    _one_line_error(load_mdp, path, match=r"missing key\(s\) P_indices, P_indptr, P_shape")


def test_invalid_mdp_in_file_reports_the_validation_error(tmp_path):
    path = tmp_path / "bad.npz"
    mdp = random_mdp(4, 2, rng=0)
    arrays = _arrays(mdp)
    P = mdp.P.copy()
    P[3, 1] *= 0.97
    arrays["P"] = P
    _write_npz(path, **arrays)
    _one_line_error(load_mdp, path, match=r"bad\.npz: invalid MDP: P\[3, 1, :\] sums to 0\.97, expected 1")
    arrays = _arrays(mdp)
    arrays["gamma"] = np.array([0.9, 0.8])
    _write_npz(path, **arrays)
    _one_line_error(load_mdp, path, match=r"gamma has shape \(2,\), expected a scalar")
    arrays = _arrays(mdp)
    arrays["r"] = np.array(["a", "b"])
    _write_npz(path, **arrays)
    _one_line_error(load_mdp, path, match=r"key 'r' has dtype <U1, expected a real number array")


def test_malformed_sparse_arrays_are_reported(tmp_path):
    path = tmp_path / "csr.npz"
    mdp = random_mdp(3, 2, rng=0)
    _write_npz(path, P_data=np.ones(6), P_indices=np.array([0, 1, 2, 0, 1, 7]),
               P_indptr=np.arange(7), P_shape=np.array([6, 3]), r=mdp.r, rho=mdp.rho,
               gamma=np.array(0.9))
    _one_line_error(load_mdp, path, match=r"csr\.npz: malformed sparse P")


# ------------------------------------------------------------------ .json errors
@pytest.mark.parametrize("text, pattern", [
    ('{"P": [[[1.0]]], "r": [[0]], "rho": [1], ', r"invalid JSON at line 1, column \d+"),
    ('[1, 2, 3]', r"top-level JSON value is a list, expected an object"),
    ('{"P": [[[1.0]]], "r": [[0]]}', r"missing key\(s\) rho, gamma \(found: P, r\)"),
    ('{"P": [[[1.0]]], "P_sparse": {}, "r": [[0]], "rho": [1], "gamma": 0.5}', r"both 'P' and 'P_sparse'"),
    ('{"P_sparse": {"shape": [1, 1]}, "r": [[0]], "rho": [1], "gamma": 0.5}',
     r"'P_sparse' is missing key\(s\) data, indices, indptr"),
    ('{"P": [[[1.0]]], "r": [[0]], "rho": [1], "gamma": "0.5"}', r"gamma is '0\.5', expected a number"),
    ('{"P": [[[0.5]]], "r": [[0]], "rho": [1], "gamma": 0.5}', r"invalid MDP: P\[0, 0, :\] sums to 0\.5"),
    ('{"P": [[[1.0]]], "r": [[0]], "rho": [1], "gamma": 1.0}', r"invalid MDP: gamma is 1\.0"),
    ('{"P": [[[1.0, "x"]]], "r": [[0]], "rho": [1], "gamma": 0.5}', r'P\[0, 0, 1\] is the JSON value "x", expected a number'),
], ids=["truncated", "not-object", "missing", "both-P", "csr-keys", "gamma-string", "row-sum",
        "gamma-1", "non-numeric"])
def test_json_errors_name_file_and_problem(tmp_path, text, pattern):
    path = tmp_path / "m.json"
    path.write_text(text)
    msg = _one_line_error(load_mdp, path, match=pattern)
    assert msg.startswith(str(path) + ": ")


def test_non_utf8_json_and_unknown_suffix_and_missing_file(tmp_path):
    path = tmp_path / "m.json"
    path.write_bytes(b"\xff\xfe{}")
    _one_line_error(load_mdp, path, match=r"is not UTF-8 text")
    _one_line_error(load_mdp, tmp_path / "m.pkl", match=r"unsupported MDP file type '\.pkl'")
    _one_line_error(load_mdp, tmp_path / "absent.npz", match=r"absent\.npz: no such file")
    _one_line_error(load_mdp, tmp_path / "absent.json", match=r"absent\.json: no such file")
    with pytest.raises(MDPFileError):
        save_mdp(random_mdp(2, 2, rng=0), tmp_path / "m.txt")
    assert issubclass(MDPFileError, ValueError)


# ------------------------------------------------------------------ theta files
@pytest.mark.parametrize("suffix", [".npy", ".npz"])
def test_theta_round_trip_and_flat_shape(tmp_path, suffix):
    theta = np.random.default_rng(0).standard_normal((4, 3))
    save_theta(theta, tmp_path / f"t{suffix}")
    np.testing.assert_array_equal(load_theta(tmp_path / f"t{suffix}", 4, 3), theta)
    np.save(tmp_path / "flat.npy", theta.ravel())
    np.testing.assert_array_equal(load_theta(tmp_path / "flat.npy", 4, 3), theta)
    with open(tmp_path / "single.npz", "wb") as fh:
        np.savez(fh, logits=theta)                       # one array under another name
    np.testing.assert_array_equal(load_theta(tmp_path / "single.npz", 4, 3), theta)


def test_bad_theta_files_give_one_line_errors_naming_file_and_problem(tmp_path):
    np.save(tmp_path / "wrong.npy", np.zeros((3, 3)))
    _one_line_error(load_theta, tmp_path / "wrong.npy", 4, 3,
                    match=r"wrong\.npy: theta has shape \(3, 3\), expected \(4, 3\) or \(12,\)")
    np.save(tmp_path / "obj.npy", np.array([{"a": 1}], dtype=object), allow_pickle=True)
    _one_line_error(load_theta, tmp_path / "obj.npy", 1, 1, match=r"object \(pickled\) array")
    bad = np.zeros((2, 2))
    bad[1, 0] = np.nan
    np.save(tmp_path / "nan.npy", bad)
    _one_line_error(load_theta, tmp_path / "nan.npy", 2, 2, match=r"theta\[1, 0\] is nan")
    with open(tmp_path / "two.npz", "wb") as fh:
        np.savez(fh, a=np.zeros(4), b=np.zeros(4))
    _one_line_error(load_theta, tmp_path / "two.npz", 2, 2, match=r"has keys a, b, expected 'theta'")
    raw = (tmp_path / "wrong.npy").read_bytes()
    (tmp_path / "cut.npy").write_bytes(raw[:100])
    _one_line_error(load_theta, tmp_path / "cut.npy", 3, 3, match=r"cut\.npy: not a readable \.npy file")
    _one_line_error(load_theta, tmp_path / "t.json", 3, 3, match=r"unsupported parameter file type")
    np.save(tmp_path / "str.npy", np.array(["a", "b", "c", "d"]))
    _one_line_error(load_theta, tmp_path / "str.npy", 2, 2, match=r"dtype <U1, expected real numbers")


def test_large_sparse_mdp_round_trip_stays_sparse(tmp_path):
    mdp = random_mdp(2500, 2, branching=3, rng=0)
    save_mdp(mdp, tmp_path / "big.npz")
    back = load_mdp(tmp_path / "big.npz")
    assert back.is_sparse
    assert (back.P_matrix != mdp.P_matrix).nnz == 0
    assert sp.issparse(back.P_matrix)


def test_csr_index_arrays_must_hold_integers_not_truncated_floats(tmp_path):
    """``indices: [0.7]`` used to be truncated to column 0 silently; integral floats still load."""
    mdp = random_mdp(3, 2, rng=0, sparse=True)
    Pm = mdp.P_matrix
    base = dict(P_data=Pm.data, P_indptr=Pm.indptr, P_shape=np.array(Pm.shape), r=mdp.r,
                rho=mdp.rho, gamma=np.array(mdp.gamma))
    _write_npz(tmp_path / "ok.npz", P_indices=Pm.indices.astype(np.float64), **base)
    _assert_same_mdp(load_mdp(tmp_path / "ok.npz"), mdp)
    bad = Pm.indices.astype(np.float64)
    bad[1] += 0.7
    _write_npz(tmp_path / "frac.npz", P_indices=bad, **base)
    _one_line_error(load_mdp, tmp_path / "frac.npz", match=r"frac\.npz: .*indices\[1\] is .*expected an integer")
    doc = {"P_sparse": {"shape": [2, 2], "data": [1.0, 1.0], "indices": [0, 1], "indptr": [0, 1.5, 2]},
           "r": [[0.0], [1.0]], "rho": [1.0, 0.0], "gamma": 0.5}
    (tmp_path / "ptr.json").write_text(json.dumps(doc))
    _one_line_error(load_mdp, tmp_path / "ptr.json", match=r"indptr\[1\] is 1\.5, expected an integer")


def test_a_json_integer_beyond_the_float64_range_is_an_error_but_long_exact_ones_load(tmp_path):
    path = tmp_path / "m.json"
    path.write_text('{"P": [[[1]]], "r": [[' + "1" + "0" * 30 + ']], "rho": [1], "gamma": 0}')
    assert load_mdp(path).r[0, 0] == 1e30        # 31 digits: a valid (if large) reward
    path.write_text('{"P": [[[1]]], "r": [[' + "1" * 400 + ']], "rho": [1], "gamma": 0}')
    _one_line_error(load_mdp, path, match=r"m\.json: .*400 digits")
