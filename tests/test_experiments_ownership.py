"""``experiments`` never overwrites a user's file in ``--out``, and two runs on one folder are refused."""

from __future__ import annotations

import pytest

from upg_theory import ownership
from upg_theory.errors import UserInputError
from upg_theory.experiments import runner


@pytest.mark.parametrize("name", runner.REPORT_FILES)
def test_experiments_refuses_to_overwrite_a_report_file_it_did_not_write(tmp_path, name):
    out = tmp_path / "exp"
    out.mkdir()
    (out / name).write_text("the user's own")
    with pytest.raises(UserInputError, match=rf"experiments would overwrite 1 file\(s\).*{name}"):
        runner.run_experiments(out=out, quick=True, quiet=True)
    assert (out / name).read_text() == "the user's own"
    assert not (out / "runs").exists()                  # refused before any training


def test_a_second_experiments_on_the_same_folder_is_refused(tmp_path):
    out = tmp_path / "exp"
    out.mkdir()
    with ownership.lock_output(out):
        with pytest.raises(UserInputError, match="another upg-theory experiments is writing"):
            runner.run_experiments(out=out, quick=True, quiet=True)
    assert not (out / "runs").exists()


def test_experiments_refuses_a_linked_output_folder(tmp_path):
    target = tmp_path / "elsewhere"
    target.mkdir()
    out = tmp_path / "exp"
    out.mkdir()
    (out / "figures").symlink_to(target, target_is_directory=True)
    with pytest.raises(UserInputError, match="figures is a symbolic link"):
        runner.run_experiments(out=out, quick=True, quiet=True)
    assert sorted(p.name for p in out.iterdir()) == ["figures"]
