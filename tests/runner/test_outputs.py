"""Outputs appear under their final names only when a recording completes; files and folders."""

from __future__ import annotations

from fuzzyh_batch.runner.outputs import AtomicOutputs


def test_files_and_folders_are_renamed_on_commit_replacing_an_earlier_run(tmp_path):
    (tmp_path / "bag").mkdir()
    (tmp_path / "bag" / "old.db3").write_text("old")
    (tmp_path / "a.csv").write_text("old")
    outputs = AtomicOutputs(tmp_path)
    csv_tmp, bag_tmp = outputs.path("a.csv"), outputs.path("bag")
    assert csv_tmp.name == "a.csv.partial" and bag_tmp.name == "bag.partial"
    csv_tmp.write_text("new")
    bag_tmp.mkdir()
    (bag_tmp / "new.db3").write_text("new")
    assert outputs.commit() == [tmp_path / "a.csv", tmp_path / "bag"]
    assert (tmp_path / "a.csv").read_text() == "new"
    assert [p.name for p in (tmp_path / "bag").iterdir()] == ["new.db3"]
    assert not list(tmp_path.glob("*.partial"))


def test_discard_removes_stale_results_and_keeps_the_incomplete_ones(tmp_path):
    (tmp_path / "bag").mkdir()
    (tmp_path / "a.csv").write_text("from an earlier run")
    outputs = AtomicOutputs(tmp_path)
    outputs.path("a.csv").write_text("half")
    outputs.path("bag")
    outputs.discard()
    assert not (tmp_path / "a.csv").exists() and not (tmp_path / "bag").exists()
    assert outputs.leftovers() == [tmp_path / "a.csv.partial"]
