"""A folder committed whole (``committed_folder``): a failed run leaves the earlier result byte for byte,
a finished one replaces it entirely, and paths written inside map to their committed place."""

from __future__ import annotations

import errno

import pytest

from fingerexo_cli.errors import OutputError
from fingerexo_cli.io.store import committed_folder, final_path, write_text


def _snapshot(folder):
    return {p.relative_to(folder).as_posix(): p.read_bytes() for p in sorted(folder.rglob("*"))
            if p.is_file() and not p.name.startswith(".fingerexo")}


def test_a_failed_run_leaves_the_earlier_result_byte_for_byte(tmp_path):
    out = tmp_path / "out"
    with committed_folder(out, "test") as folder:
        write_text(folder / "report.json", "first")
        (folder / "sub").mkdir()
        write_text(folder / "sub" / "model.xml", "<mujoco/>")
    before = _snapshot(out)
    with pytest.raises(OutputError, match="No space left") as failure:
        with committed_folder(out, "test") as folder:
            write_text(folder / "sub_new.xml", "second")          # written, then the disk fills up
            raise OSError(errno.ENOSPC, "No space left on device", str(folder / "report.json"))
    assert str(out / "report.json") in str(failure.value), "the error names the folder the user gave"
    assert _snapshot(out) == before
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".out.")], "a staging folder was left behind"


def test_a_finished_run_replaces_the_folder_entirely(tmp_path):
    out = tmp_path / "out"
    with committed_folder(out, "test") as folder:
        write_text(folder / "old_only.txt", "earlier run")
        write_text(folder / "both.txt", "earlier")
    with committed_folder(out, "test") as folder:
        write_text(folder / "both.txt", "later")
        assert (out / "old_only.txt").is_file(), "the earlier result stays readable until the commit"
    assert _snapshot(out) == {"both.txt": b"later"}


def test_a_users_own_files_in_the_folder_are_left_as_they_are(tmp_path):
    """``--out data/`` beside the measured trials: the commit replaces what the last run wrote (and what
    this one writes), never the user's files, whatever the run."""
    out = tmp_path / "data"
    out.mkdir()
    (out / "trial.csv").write_text("measured")
    with committed_folder(out, "test") as folder:
        write_text(folder / "report.json", "first")
        write_text(folder / "first_only.png", "plot")
    with committed_folder(out, "test") as folder:
        write_text(folder / "report.json", "second")
    assert _snapshot(out) == {"trial.csv": b"measured", "report.json": b"second"}


def test_another_commands_outputs_in_the_folder_are_left_as_they_are(tmp_path):
    """``fingerexo plot X --out X`` (or ``export``) beside a ``run`` in X: each replaces its own outputs only."""
    out = tmp_path / "run"
    with committed_folder(out, "run") as folder:
        write_text(folder / "metrics.parquet", "rows")
    for _ in range(2):
        with committed_folder(out, "plot") as folder:
            write_text(folder / "heatmap.png", "png")
    with committed_folder(out, "run") as folder:
        write_text(folder / "metrics.parquet", "rows again")
    assert _snapshot(out) == {"metrics.parquet": b"rows again", "heatmap.png": b"png"}


def test_paths_written_inside_map_to_the_committed_folder(tmp_path):
    out = tmp_path / "out"
    with committed_folder(out, "test") as folder:
        inside = folder / "a" / "b.txt"
        assert folder != out and final_path(inside) == out / "a" / "b.txt"
    assert final_path(tmp_path / "elsewhere.txt") == tmp_path / "elsewhere.txt"


def test_a_killed_runs_staging_folder_is_cleared_by_the_next_run(tmp_path):
    out = tmp_path / "out"
    stale = tmp_path / ".out.staging-999999"
    stale.mkdir()
    write_text(stale / "partial.txt", "half")
    with committed_folder(out, "test") as folder:
        write_text(folder / "done.txt", "whole")
    assert not stale.exists() and _snapshot(out) == {"done.txt": b"whole"}


def test_a_manifest_written_inside_names_the_committed_paths(tmp_path):
    """A model written in the staging folder and run from there (``reproduce --ensemble``'s members, a
    nested committed folder inside): the manifest records where it lies once committed."""
    import json

    from fingerexo_cli.io.store import write_manifest

    out = tmp_path / "out"
    with committed_folder(out, "test") as folder:
        model = write_text(folder / "models" / "m.xml", "<mujoco/>")
        with committed_folder(folder / "member", "test") as inner:
            write_manifest(inner / "manifest.json", {"model": str(model)}, {"study": str(inner / "s.yaml")})
    body = json.loads((out / "member" / "manifest.json").read_text())
    assert body["spec"]["model"] == str(out / "models" / "m.xml") and body["study"] == str(out / "member" / "s.yaml")
    assert (out / "models" / "m.xml").is_file()


def test_a_folder_without_a_parent_to_stage_beside_stages_inside_itself(tmp_path, monkeypatch):
    """``--out .`` and a parent that takes no new folder: the staging folder is a hidden one inside, which
    the commit does not count as an output, and which is gone afterwards."""
    from pathlib import Path

    out = tmp_path / "here"
    out.mkdir()
    (out / "mine.txt").write_text("user")
    monkeypatch.chdir(out)
    with committed_folder(Path("."), "test") as folder:
        assert folder.parent == Path(".")
        write_text(folder / "report.json", "dot")
    real_mkdir = Path.mkdir

    def mkdir(self, *args, **kwargs):
        if self.parent == tmp_path and ".staging-" in self.name:
            raise PermissionError(13, "Permission denied", str(self))
        return real_mkdir(self, *args, **kwargs)

    monkeypatch.setattr(Path, "mkdir", mkdir)
    with committed_folder(out, "test") as folder:
        assert folder.parent == out
        write_text(folder / "report.json", "read-only parent")
    assert _snapshot(out) == {"mine.txt": b"user", "report.json": b"read-only parent"}
    assert not [p for p in out.iterdir() if ".staging-" in p.name or ".previous-" in p.name]
