"""Atomic writes: all-or-nothing files and folders, refusals, ordinary permissions."""

from __future__ import annotations

import os

import pytest

from utmr.atomic import atomic_directory, atomic_write_json, atomic_write_text, refuse_existing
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
    with pytest.raises(OSError, match="disk full"):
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
    assert [p.name for p in target.iterdir()] == ["done.png"]
    with pytest.raises(UtmrError, match="not empty"):
        with atomic_directory(target):
            pass
    with atomic_directory(target, force=True) as tmp:
        (tmp / "new.png").write_bytes(b"y")
    assert [p.name for p in target.iterdir()] == ["new.png"]
    assert [p.name for p in tmp_path.iterdir()] == ["out"]


def test_refuse_existing(tmp_path):
    path = tmp_path / "x"
    refuse_existing(path, force=False)
    path.write_text("")
    with pytest.raises(UtmrError, match="--force"):
        refuse_existing(path, force=False)
    refuse_existing(path, force=True)
