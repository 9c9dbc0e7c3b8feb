"""Atomic writes: all-or-nothing files and folders, refusals, ordinary permissions."""

from __future__ import annotations

import os

import pytest

from utmr.atomic import OUTPUT_RECORD, atomic_directory, atomic_write_json, atomic_write_text, refuse_existing
from utmr.errors import UtmrError


def test_file_is_replaced_whole_and_gets_umask_permissions(tmp_path):
    path = tmp_path / "a.json"
    atomic_write_json(path, {"v": 1})
    atomic_write_json(path, {"v": 2})
    assert path.read_text() == '{\n  "v": 2\n}\n'
    mask = os.umask(0)
    os.umask(mask)
    assert path.stat().st_mode & 0o777 == 0o666 & ~mask
    assert [p.name for p in tmp_path.iterdir()] == ["a.json"]


def test_failed_write_keeps_the_old_file(tmp_path, monkeypatch):
    path = tmp_path / "a.txt"
    atomic_write_text(path, "old")

    def broken(fd):
        raise OSError("disk full")

    monkeypatch.setattr(os, "fsync", broken)
    with pytest.raises(UtmrError, match=r"a.txt: cannot write it \(disk full\); the old file, if any, is untouched"):
        atomic_write_text(path, "new")
    assert path.read_text() == "old"
    assert [p.name for p in tmp_path.iterdir()] == ["a.txt"]


def test_directory_is_all_or_nothing(tmp_path):
    target = tmp_path / "out"
    with pytest.raises(RuntimeError):
        with atomic_directory(target) as tmp:
            (tmp / "half.png").write_bytes(b"x")
            raise RuntimeError("interrupted")
    assert list(tmp_path.iterdir()) == []
    with atomic_directory(target) as tmp:
        (tmp / "done.png").write_bytes(b"x")
    assert sorted(p.name for p in target.iterdir()) == [OUTPUT_RECORD, "done.png"]
    with pytest.raises(UtmrError, match="not empty"):
        with atomic_directory(target):
            pass
    with atomic_directory(target, force=True) as tmp:
        (tmp / "new.png").write_bytes(b"y")
        (tmp / "plots").mkdir()
        (tmp / "plots" / "a.png").write_bytes(b"z")
    assert sorted(p.name for p in target.iterdir()) == [OUTPUT_RECORD, "new.png", "plots"]
    assert [p.name for p in tmp_path.iterdir()] == ["out"]
    with atomic_directory(target, force=True) as tmp:  # its own earlier output, subfolders too
        (tmp / "again.png").write_bytes(b"w")
    assert sorted(p.name for p in target.iterdir()) == [OUTPUT_RECORD, "again.png"]


def test_force_never_deletes_files_utmr_did_not_write(tmp_path):
    mine = tmp_path / "thesis"
    mine.mkdir()
    (mine / "thesis.docx").write_text("years of work")
    with pytest.raises(UtmrError, match="did not write it"):
        with atomic_directory(mine, force=True) as tmp:
            (tmp / "truth.json").write_text("{}")
    assert [p.name for p in mine.iterdir()] == ["thesis.docx"]
    out = tmp_path / "out"
    with atomic_directory(out) as tmp:
        (tmp / "a.png").write_bytes(b"x")
    (out / "notes.txt").write_text("added by hand")
    with pytest.raises(UtmrError, match=r"did not write or that were changed since \(notes.txt\)"):
        with atomic_directory(out, force=True):
            pass
    assert sorted(p.name for p in out.iterdir()) == [OUTPUT_RECORD, "a.png", "notes.txt"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out", "thesis"]


def test_current_folder_and_dot_paths(tmp_path, monkeypatch):
    here = tmp_path / "here"
    here.mkdir()
    monkeypatch.chdir(here)
    for path in (".", "..", "sub/.."):
        with pytest.raises(UtmrError, match="current folder or holds it"):
            with atomic_directory(path, force=True):
                pass
    with atomic_directory("sub/../out") as tmp:  # resolved, so the temporary folder has a name
        (tmp / "a.png").write_bytes(b"x")
    assert sorted(p.name for p in here.iterdir()) == ["out"]


@pytest.mark.parametrize("refused", [
    lambda src, dst: str(src).endswith(".partial"),  # the final rename of the new folder
    lambda src, dst: str(dst).endswith(".old"),  # moving the earlier output aside
], ids=["final rename", "move aside"])
def test_a_failed_rename_leaves_the_old_folder_and_nothing_else(tmp_path, monkeypatch, refused):
    out = tmp_path / "out"
    with atomic_directory(out) as tmp:
        (tmp / "old.png").write_bytes(b"x")
    real_replace = os.replace

    def replace(src, dst):
        if refused(src, dst):
            raise OSError(16, "Device or resource busy")
        real_replace(src, dst)

    monkeypatch.setattr(os, "replace", replace)
    with pytest.raises(OSError, match="busy"):
        with atomic_directory(out, force=True) as tmp:
            (tmp / "new.png").write_bytes(b"y")
    monkeypatch.undo()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out"]
    assert sorted(p.name for p in out.iterdir()) == [OUTPUT_RECORD, "old.png"]


def test_refuse_existing(tmp_path):
    path = tmp_path / "x"
    refuse_existing(path, force=False)
    path.write_text("")
    with pytest.raises(UtmrError, match="--force"):
        refuse_existing(path, force=False)
    refuse_existing(path, force=True)
    with pytest.raises(UtmrError, match="is a folder"):
        refuse_existing(tmp_path, force=True)


def test_force_refuses_an_earlier_output_whose_files_were_changed(tmp_path):
    out = tmp_path / "out"
    with atomic_directory(out) as tmp:
        (tmp / "a.png").write_bytes(b"x")
        (tmp / "plots").mkdir()
        (tmp / "plots" / "p.png").write_bytes(b"y")
    (out / "a.png").write_bytes(b"edited by hand")
    with pytest.raises(UtmrError, match=r"changed since \(a.png\)"):
        with atomic_directory(out, force=True):
            pass
    assert (out / "a.png").read_bytes() == b"edited by hand"
    (out / "a.png").unlink()
    import shutil
    shutil.rmtree(out / "plots")
    (out / "plots").write_text("my notes, where the plots folder was")
    with pytest.raises(UtmrError, match=r"changed since \(plots\)"):
        with atomic_directory(out, force=True):
            pass
    assert (out / "plots").read_text().startswith("my notes")


def test_a_folder_filled_meanwhile_is_not_replaced_without_force(tmp_path):
    out = tmp_path / "out"
    with pytest.raises(UtmrError, match="not empty"):
        with atomic_directory(out) as tmp:
            (tmp / "mine.png").write_bytes(b"x")
            out.mkdir()
            (out / "theirs.png").write_bytes(b"y")  # another run finished first
    assert [p.name for p in out.iterdir()] == ["theirs.png"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out"]


def test_an_output_folder_may_not_hold_an_input(tmp_path):
    from utmr.atomic import check_not_holding

    source = tmp_path / "series" / "IM_0001"
    check_not_holding(tmp_path / "out", [source, None])
    for out in (tmp_path / "series", tmp_path):
        with pytest.raises(UtmrError, match="holds the input"):
            check_not_holding(out, [source])

