"""The CLI's garbage-collector setting (upg_theory.gc_tuning): fewer full collections, nothing else."""

from __future__ import annotations

import gc

import pytest

from upg_theory import cli
from upg_theory.gc_tuning import FULL_COLLECTION_THRESHOLD, relax_full_collections


@pytest.fixture
def restore_gc_thresholds():
    old = gc.get_threshold()
    yield
    gc.set_threshold(*old)


def test_full_collections_are_rarer_and_young_generations_unchanged(restore_gc_thresholds):
    gc.set_threshold(700, 10, 10)
    assert relax_full_collections() == (700, 10, 10)
    assert gc.get_threshold() == (700, 10, FULL_COLLECTION_THRESHOLD)
    assert FULL_COLLECTION_THRESHOLD > 10  # CPython's default: the setting must relax it


def test_a_higher_threshold_already_set_is_kept(restore_gc_thresholds):
    gc.set_threshold(500, 5, 10 * FULL_COLLECTION_THRESHOLD)
    relax_full_collections()
    assert gc.get_threshold() == (500, 5, 10 * FULL_COLLECTION_THRESHOLD)


def test_every_cli_command_runs_with_relaxed_full_collections(restore_gc_thresholds, capsys):
    gc.set_threshold(700, 10, 10)
    assert cli.main(["proofs", "--prefix", "lemma7.eq59.bound"]) == 0
    assert "lemma7.eq59.bound" in capsys.readouterr().out
    assert gc.get_threshold() == (700, 10, FULL_COLLECTION_THRESHOLD)
