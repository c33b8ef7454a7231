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


def test_a_json_file_larger_than_the_cap_is_read_only_up_to_the_cap(capsys, tmp_path, monkeypatch):
    import tabular_mdps.io as io_mod

    path = tmp_path / "huge.json"
    with open(path, "wb") as fh:                  # a sparse file: no disk space is used
        fh.truncate(io_mod.MAX_JSON_BYTES + (1 << 20))
    reads = []
    real_open = io_mod._open_regular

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

    monkeypatch.setattr(io_mod, "_open_regular", lambda p: Counting(real_open(p)))
    code, _, err = _run(capsys, ["exact", "--mdp", path])
    _one_line(code, err, "huge.json", "larger than")
    assert reads == [io_mod.MAX_JSON_BYTES + 1]   # one bounded read, not read() to the end


@pytest.mark.parametrize("suffix", [".json", ".npz"])
def test_dev_zero_is_refused_as_a_device_before_it_is_read(capsys, tmp_path, suffix):
    if not Path("/dev/zero").exists():
        pytest.skip("no /dev/zero on this system: the endless-device case needs it")
    link = tmp_path / f"zero{suffix}"
    link.symlink_to("/dev/zero")
    code, _, err = _run(capsys, ["exact", "--mdp", link])
    _one_line(code, err, f"zero{suffix}", "character device", "not a regular file")


def test_a_folder_as_mdp_or_theta_is_refused_as_a_folder(capsys, tmp_path, mdp_file):
    folder = tmp_path / "dir.npz"
    folder.mkdir()
    code, _, err = _run(capsys, ["exact", "--mdp", folder])
    _one_line(code, err, "dir.npz", "is a folder")
    theta = tmp_path / "dir.npy"
    theta.mkdir()
    code, _, err = _run(capsys, ["exact", "--mdp", mdp_file, "--theta", theta])
    _one_line(code, err, "dir.npy", "is a folder")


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


def _budget(monkeypatch, available: int) -> None:
    """Pretend the machine has ``available`` bytes of memory free."""
    import tabular_mdps.memory as memory

    monkeypatch.setattr(memory, "available_memory", lambda: available)


def test_an_npz_inflating_beyond_the_memory_available_is_refused_before_decompressing(
        capsys, tmp_path, monkeypatch):
    path = tmp_path / "zeros.npz"
    np.savez_compressed(path, P=np.zeros((500, 4, 500)), r=np.zeros((500, 4)),
                        rho=np.zeros(500), gamma=np.array(0.5))     # P: 8 MB inflated, 8 kB on disk
    assert path.stat().st_size < 100_000
    _budget(monkeypatch, 10 << 20)              # 10 MiB free: half of it is 5 MiB < 8 MB
    decompressed = []
    monkeypatch.setattr(np, "load", lambda *a, **k: decompressed.append(a) or 1 / 0)
    code, _, err = _run(capsys, ["exact", "--mdp", path])
    _one_line(code, err, "zeros.npz", "GB of memory", "available")
    assert decompressed == []                    # refused from the zip directory and the headers


def test_the_memory_cap_follows_the_memory_available(tmp_path, monkeypatch):
    from tabular_mdps import MDPFileError, load_mdp

    mdp = random_mdp(60, 4, rng=0)              # P: 115 kB as float64
    path = tmp_path / "m.npz"
    save_mdp(mdp, path)
    _budget(monkeypatch, 100 << 20)
    assert load_mdp(path).shape == (60, 4)
    _budget(monkeypatch, 100 << 10)
    with pytest.raises(MDPFileError, match="m.npz: loading its arrays"):
        load_mdp(path)


def test_a_theta_npy_larger_than_the_memory_available_is_refused(capsys, tmp_path, mdp_file,
                                                                 monkeypatch):
    theta = tmp_path / "t.npy"
    np.save(theta, np.zeros((3, 2)))
    header = np.lib.format.header_data_from_array_1_0(np.zeros((3, 2)))
    header["shape"] = (10 ** 6, 10 ** 6)        # claims 8 TB; np.load would allocate it first
    with open(theta, "wb") as fh:
        np.lib.format.write_array_header_1_0(fh, header)
    code, _, err = _run(capsys, ["exact", "--mdp", mdp_file, "--theta", theta])
    _one_line(code, err, "t.npy", "(1000000, 1000000)", "GB of memory")


def test_loading_a_dense_npz_keeps_a_single_copy_of_the_kernel(tmp_path):
    """The model adopts the array read from the file instead of copying it (peak ~1.1 x P)."""
    import tracemalloc

    from tabular_mdps import load_mdp

    rng = np.random.default_rng(0)
    P = rng.random((200, 10, 200))
    P /= P.sum(axis=-1, keepdims=True)
    path = tmp_path / "m.npz"
    np.savez(path, P=P, r=np.zeros((200, 10)), rho=np.full(200, 1 / 200), gamma=np.array(0.5))
    tracemalloc.start()
    try:
        mdp = load_mdp(path)
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    np.testing.assert_array_equal(mdp.P, P)
    assert not mdp.P.flags.writeable
    # one copy of P (3.2 MB) plus boolean masks of validation (1-2 bytes per entry): 1.13 x
    # measured; two copies (the loaded array and the model's) would be above 2 x
    assert peak < 1.4 * P.nbytes, peak / P.nbytes


@pytest.mark.parametrize("layout", ["dense", "transition_rewards", "sparse_r_data"])
def test_the_load_estimate_bounds_the_measured_peak_memory(tmp_path, layout):
    import tracemalloc

    import tabular_mdps.io as io_mod
    from tabular_mdps import load_mdp

    rng = np.random.default_rng(1)
    if layout == "sparse_r_data":
        m = random_mdp(2000, 4, branching=5, rng=0, sparse=True)
        Pm = m.P_matrix
        arrays = dict(P_data=Pm.data, P_indices=Pm.indices, P_indptr=Pm.indptr,
                      P_shape=np.array(Pm.shape), r_data=rng.random(Pm.nnz), rho=m.rho)
    else:
        P = rng.random((150, 8, 150))
        P /= P.sum(axis=-1, keepdims=True)
        r = rng.random((150, 8, 150) if layout == "transition_rewards" else (150, 8))
        arrays = dict(P=P, r=r, rho=np.full(150, 1 / 150))
    arrays["gamma"] = np.array(0.9)
    path = tmp_path / "m.npz"
    np.savez(path, **arrays)
    estimate = io_mod.load_peak_bytes((k, a.size, a.dtype.itemsize, a.dtype == np.float64)
                                      for k, a in arrays.items())
    tracemalloc.start()
    try:
        load_mdp(path)
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    assert peak <= estimate, (peak, estimate)
    assert estimate < 1.5 * peak, (peak, estimate)   # an upper bound, not a wild one


def test_available_memory_is_the_smaller_of_system_and_cgroup_with_a_fallback(monkeypatch):
    import tabular_mdps.memory as memory

    monkeypatch.setattr(memory, "_meminfo_available", lambda: 8 << 30)
    monkeypatch.setattr(memory, "_cgroup_room", lambda: 2 << 30)
    assert memory.available_memory() == 2 << 30
    assert memory.memory_budget() == int(memory.MEMORY_FRACTION * (2 << 30))
    monkeypatch.setattr(memory, "_cgroup_room", lambda: None)
    assert memory.available_memory() == 8 << 30
    monkeypatch.setattr(memory, "_meminfo_available", lambda: None)
    monkeypatch.setattr(memory, "_sysconf_available", lambda: None)
    assert memory.available_memory() == memory.FALLBACK_AVAILABLE_BYTES


def test_available_memory_on_this_machine_is_positive_and_below_its_total():
    import tabular_mdps.memory as memory

    found = memory.available_memory()
    assert found > 0
    if hasattr(os, "sysconf") and "SC_PHYS_PAGES" in os.sysconf_names:
        assert found <= os.sysconf("SC_PHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")


_AUGMENT_SCRIPT = """
import resource, sys
resource.setrlimit(resource.RLIMIT_AS, (4 << 30, 4 << 30))   # a regression fails, not the host
from tabular_mdps import from_gymnasium

class Env:                       # Taxi's size: 500 states, 6 actions, one outcome each
    def __init__(self, T):
        self.P = {s: {a: [(1.0, (s + a) % 500, -1.0, s == 0)] for a in range(6)} for s in range(500)}
        self._max_episode_steps = T

for T in (10 ** 6, 10 ** 9):
    try:
        from_gymnasium(Env(T), gamma=0.99, time_limit="augment")
        print("accepted", T)
    except ValueError as exc:
        print("refused", exc)
    except MemoryError:
        print("memory-error", T)
"""


def test_augmenting_a_time_limit_of_1e6_or_1e9_is_refused_up_front():
    import subprocess
    import sys
    import time

    t0 = time.perf_counter()
    out = subprocess.run([sys.executable, "-c", _AUGMENT_SCRIPT], capture_output=True, text=True,
                         timeout=120, check=True).stdout.strip().splitlines()
    assert len(out) == 2, out
    for line, T in zip(out, (10 ** 6, 10 ** 9)):
        assert line.startswith("refused") and f"T = {T}" in line and "GB of memory" in line, line
    assert time.perf_counter() - t0 < 60          # up front: no table of T copies is built


def test_verify_refuses_an_mdp_whose_default_horizon_cannot_run_before_any_work(
        capsys, tmp_path, monkeypatch):
    import upg_theory.verify.runner as runner

    def never(*a, **k):
        raise AssertionError("verify started its cases")

    monkeypatch.setattr(runner, "make_executor", never)
    mdp = random_mdp(3, 2, gamma=1 - 1e-9, rng=0)   # default horizon round(1/(1-gamma)) = 1e9
    path = tmp_path / "long.npz"
    save_mdp(mdp, path)
    out = tmp_path / "report"
    code, _, err = _run(capsys, ["verify", "--quiet", "--mdp", path, "--out", out])
    _one_line(code, err, "long.npz", "default horizon round(1/(1-gamma)) = 10000000", "GB")
    assert not out.exists()


# ------------------------------------------------------------------ numbers that are not numbers
@pytest.mark.parametrize("field, text, where", [
    ("P", '[[["1.0"]]]', 'P[0, 0, 0] is the JSON value "1.0"'),
    ("P", '[[[true]]]', "P[0, 0, 0] is the JSON value true"),
    ("rho", '[true]', "rho[0] is the JSON value true"),
    ("r", '[["0.5"]]', 'r[0, 0] is the JSON value "0.5"'),
    ("r", '[[null]]', "r[0, 0] is the JSON value null"),
])
def test_json_strings_booleans_and_nulls_are_not_accepted_as_numbers(capsys, tmp_path, field,
                                                                     text, where):
    doc = {"P": "[[[1.0]]]", "r": "[[0.5]]", "rho": "[1]", "gamma": "0.5", field: text}
    path = tmp_path / "m.json"
    path.write_text("{" + ", ".join(f'"{k}": {v}' for k, v in doc.items()) + "}")
    code, _, err = _run(capsys, ["exact", "--mdp", path])
    _one_line(code, err, "m.json", where, "expected a number")


@pytest.mark.parametrize("key, value", [("data", '["1", "1"]'), ("indices", "[false, true]"),
                                        ("indptr", "[0, true, 2]")])
def test_json_csr_fields_refuse_strings_and_booleans(capsys, tmp_path, key, value):
    csr = {"shape": "[2, 2]", "data": "[1.0, 1.0]", "indices": "[0, 1]", "indptr": "[0, 1, 2]",
           key: value}
    path = tmp_path / "csr.json"
    path.write_text('{"P_sparse": {' + ", ".join(f'"{k}": {v}' for k, v in csr.items())
                    + '}, "r": [[1.0], [0.0]], "rho": [1.0, 0.0], "gamma": 0.5}')
    code, _, err = _run(capsys, ["exact", "--mdp", path])
    _one_line(code, err, "csr.json", f"P_sparse.{key}[", "expected a number")


def test_an_npz_with_both_a_dense_and_a_sparse_kernel_is_refused(capsys, tmp_path):
    mdp = random_mdp(3, 2, rng=0)
    Pm = mdp.to_sparse().P_matrix
    path = tmp_path / "both.npz"
    np.savez(path, P=mdp.P, P_data=Pm.data, P_indices=Pm.indices, P_indptr=Pm.indptr,
             P_shape=np.array(Pm.shape), r=mdp.r, rho=mdp.rho, gamma=np.array(mdp.gamma))
    code, _, err = _run(capsys, ["exact", "--mdp", path])
    _one_line(code, err, "both.npz", "both 'P' and the sparse")


def test_boolean_arrays_in_an_npz_are_not_numbers(capsys, tmp_path):
    path = tmp_path / "bool.npz"
    np.savez(path, P=np.ones((1, 1, 1), dtype=bool), r=np.zeros((1, 1)), rho=np.ones(1),
             gamma=np.array(0.5))
    code, _, err = _run(capsys, ["exact", "--mdp", path])
    _one_line(code, err, "bool.npz", "key 'P' has dtype bool")


@pytest.mark.parametrize("big", [1e308, -1e308])
def test_logits_of_1e308_are_refused_naming_the_file_and_entry(capsys, tmp_path, mdp_file, big):
    theta = tmp_path / "t.npy"
    np.save(theta, np.array([[0.0, 1.0], [big, -big], [2.0, 3.0]]))
    code, _, err = _run(capsys, ["sample", "--mdp", mdp_file, "--theta", theta,
                                 "--estimator", "ugpomdp", "--n", "100"])
    _one_line(code, err, "t.npy", "theta[1, 0]", "overflow")


def test_the_largest_accepted_logits_run_without_overflow_warnings(capsys, tmp_path, mdp_file):
    import warnings

    from tabular_mdps.io import MAX_ABS_LOGIT

    theta = tmp_path / "t.npy"
    np.save(theta, np.array([[0.0, 1.0], [MAX_ABS_LOGIT, -MAX_ABS_LOGIT], [2.0, 3.0]]))
    with warnings.catch_warnings():
        warnings.simplefilter("error")           # an overflow warning fails the test
        code, out, err = _run(capsys, ["sample", "--mdp", mdp_file, "--theta", theta,
                                       "--estimator", "ugpomdp", "--n", "100", "--json"])
    assert code == 0, err
    doc = json.loads(out)
    assert np.all(np.isfinite(doc["mean_se"])) and np.isfinite(doc["second_moment_se"])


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


def test_an_unreachable_scheduler_leaves_nothing_behind(capsys, tmp_path, unreachable_dask):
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
