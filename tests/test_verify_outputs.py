"""``verify`` touches only its own files: the manifest, links out of ``--out``, the lock."""

from __future__ import annotations

import hashlib
import json

import pytest

from upg_theory.cli import main
from upg_theory.errors import UserInputError
from upg_theory.verify import outputs


@pytest.fixture(scope="module")
def earlier_run(tmp_path_factory):
    """A finished ``verify --quick`` with a user's own files placed in its folders beforehand."""
    out = tmp_path_factory.mktemp("own") / "paper"
    (out / "figures").mkdir(parents=True)
    (out / "mdps").mkdir()
    (out / "figures" / "my_plot.pdf").write_text("x")
    (out / "mdps" / "mine.npz").write_text("y")
    assert main(["verify", "--quick", "--quiet", "--seed", "3", "--out", str(out)]) == 0
    return out


def test_verify_never_removes_a_file_it_did_not_write(earlier_run, capsys):
    """The reported fault: a user's plot and MDP in the output folders were deleted."""
    out = earlier_run
    assert (out / "figures" / "my_plot.pdf").read_text() == "x"
    assert (out / "mdps" / "mine.npz").read_text() == "y"
    manifest = outputs.read_manifest(out)
    assert "figures/fig1.png" in manifest and "figures/my_plot.pdf" not in manifest


def _record(out, rel, text):
    """Make ``rel`` a file that an earlier run wrote (recorded in the manifest with its hash)."""
    (out / rel).write_text(text)
    doc = json.loads((out / outputs.MANIFEST_NAME).read_text())
    doc["files"][rel] = hashlib.sha256(text.encode()).hexdigest()
    (out / outputs.MANIFEST_NAME).write_text(json.dumps(doc))


def test_a_file_an_earlier_run_wrote_is_removed_only_while_unchanged(earlier_run, capsys):
    out = earlier_run
    _record(out, "figures/fig99.png", "ours")          # an earlier run's, unchanged: removed
    _record(out, "figures/fig98.png", "ours")
    (out / "figures" / "fig98.png").write_text("edited by the user")   # changed since: kept
    capsys.readouterr()
    assert main(["verify", "--quick", "--quiet", "--seed", "3", "--resume", "--out", str(out)]) == 0
    err = capsys.readouterr().err
    assert not (out / "figures" / "fig99.png").exists()
    assert (out / "figures" / "fig98.png").read_text() == "edited by the user"
    assert "removed 1 file(s)" in err and "figures/fig99.png" in err
    assert "figures/fig98.png" in err and "my_plot.pdf" in err     # named, not touched
    assert (out / "mdps" / "mine.npz").read_text() == "y"


def test_sweep_never_follows_a_link_out_of_the_folder(tmp_path):
    """A recorded name reached through a linked folder, or itself a link, is never unlinked."""
    out, target = tmp_path / "out", tmp_path / "target"
    out.mkdir()
    target.mkdir()
    (target / "fig1.png").write_text("theirs")
    (out / "figures").symlink_to(target, target_is_directory=True)
    (out / "mdps").mkdir()
    (out / "mdps" / "a.npz").symlink_to(target / "fig1.png")
    digest = hashlib.sha256(b"theirs").hexdigest()
    removed, kept = outputs.sweep_stale(out, {"figures/fig1.png": digest, "mdps/a.npz": digest}, [])
    assert removed == []
    assert (target / "fig1.png").read_text() == "theirs"
    assert (out / "mdps" / "a.npz").is_symlink()
    assert kept == ["figures/fig1.png", "mdps/a.npz"]


def test_verify_refuses_a_linked_output_folder_before_any_work(tmp_path, capsys):
    """The reported fault: through a symlinked figures/ verify deleted files in the link's target."""
    target = tmp_path / "elsewhere"
    target.mkdir()
    (target / "keep.png").write_text("z")
    out = tmp_path / "paper"
    out.mkdir()
    (out / "figures").symlink_to(target, target_is_directory=True)
    assert main(["verify", "--quick", "--quiet", "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert "figures is a symbolic link" in err and len(err.strip().splitlines()) == 1
    assert sorted(p.name for p in target.iterdir()) == ["keep.png"]
    assert sorted(p.name for p in out.iterdir()) == ["figures"]


def test_a_folder_in_place_of_a_case_file_is_refused_before_any_case_runs(tmp_path, capsys):
    out = tmp_path / "paper"
    (out / "cases" / "estimator.rand_s3a2_g0.5.ugpomdp.json").mkdir(parents=True)
    assert main(["verify", "--quick", "--quiet", "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert "is not a regular file" in err
    assert list((out / "cases").glob("*.json")) == [out / "cases" / "estimator.rand_s3a2_g0.5.ugpomdp.json"]


def test_a_second_verify_on_the_same_folder_is_refused(tmp_path, capsys):
    out = tmp_path / "paper"
    out.mkdir()
    with outputs.lock_output(out):
        assert main(["verify", "--quick", "--quiet", "--out", str(out)]) == 2
    assert "another upg-theory verify is writing to" in capsys.readouterr().err
    assert not (out / "cases").exists()
    with outputs.lock_output(out):   # released when the holder ends: it can be taken again
        pass


@pytest.mark.parametrize("rel", ["REPORT.md", "results.json", "figures/fig1.png", "mdps/chain.npz"])
def test_verify_never_overwrites_a_file_it_did_not_write(tmp_path, capsys, rel):
    """A user's REPORT.md (or a same-named figure or MDP) in --out is refused before any work."""
    out = tmp_path / "paper"
    (out / rel).parent.mkdir(parents=True, exist_ok=True)
    (out / rel).write_text("the user's own")
    assert main(["verify", "--quick", "--quiet", "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and rel in err and "would overwrite 1 file" in err
    assert (out / rel).read_text() == "the user's own"
    assert not (out / "cases").exists()                  # refused before any case ran


def test_verify_refuses_to_overwrite_its_own_report_once_edited(earlier_run, capsys):
    """A report an earlier run wrote is replaced only while it is what that run wrote."""
    report = earlier_run / "REPORT.md"
    text = report.read_text()
    report.write_text(text + "\nmy remarks\n")
    try:
        assert main(["verify", "--quick", "--quiet", "--seed", "3", "--resume",
                     "--out", str(earlier_run)]) == 2
        assert "REPORT.md" in capsys.readouterr().err
        assert report.read_text().endswith("my remarks\n")
    finally:
        report.write_text(text)                          # the fixture's run owns it again


def test_files_written_before_a_stop_stay_owned(tmp_path):
    """The manifest is written after each stage and carries the earlier run's entries over, so
    a run stopped after writing mdps/ does not make the next run refuse its own files."""
    out = tmp_path / "out"
    (out / "mdps").mkdir(parents=True)
    (out / "REPORT.md").write_text("earlier report")
    outputs.write_manifest(out, [out / "REPORT.md"])
    (out / "mdps" / "m.npz").write_text("this run's")
    outputs.write_manifest(out, [out / "mdps" / "m.npz"], keep=outputs.read_manifest(out))
    previous = outputs.read_manifest(out)
    assert sorted(previous) == ["REPORT.md", "mdps/m.npz"]
    outputs.check_targets(out, previous, ["m"], [])      # both are ours: no refusal
    (out / "mdps" / "m.theta.npy").write_text("a stranger")
    with pytest.raises(UserInputError, match=r"1 file\(s\).*mdps/m\.theta\.npy"):
        outputs.check_targets(out, previous, ["m"], [])


def test_an_interrupt_inside_the_atomic_writer_leaves_no_temporary_case_file(tmp_path, monkeypatch,
                                                                           capsys):
    """SIGTERM can strike inside ``mkstemp``, after the temporary file exists: the interrupted
    run still removes it (it was seen once in a SIGTERM test of ``verify --jobs 2``)."""
    from upg_theory.verify import runner

    real = runner.write_text_atomic

    def struck(path, text):
        if path.parent.name == "cases":
            (path.parent / f".{path.name}.k3y9x.tmp").write_text("partial")
            raise KeyboardInterrupt
        return real(path, text)

    monkeypatch.setattr(runner, "write_text_atomic", struck)
    out = tmp_path / "paper"
    assert main(["verify", "--quick", "--quiet", "--out", str(out)]) == 130
    assert list((out / "cases").iterdir()) == []
