"""Atomic file writing: every file utmr writes goes through here.

A file is written to a temporary name in the same folder, flushed and fsynced, then renamed
over the target, so a crash or kill at any moment leaves either the old file or the new one,
never a half-written one. Folders are built the same way (:func:`atomic_directory`); with
``force`` such a folder replaces only an earlier one utmr built, never a folder holding files it
did not write.
"""

from __future__ import annotations

import contextlib
import json
import os
import shutil
import tempfile
import warnings
from pathlib import Path
from typing import Any, Iterator

from utmr.errors import UtmrError


def refuse_existing(path: str | os.PathLike, force: bool) -> None:
    """Raise :class:`UtmrError` if ``path`` is a folder, or exists and ``force`` is false."""
    p = Path(path)
    if p.is_dir():
        raise UtmrError(f"{p}: is a folder; give the name of a file to write")
    if p.exists() and not force:
        raise UtmrError(f"{p}: already exists; not overwriting (use --force to replace it)")


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def _fsync_dir(folder: Path) -> None:
    with contextlib.suppress(OSError):
        fd = os.open(folder, os.O_RDONLY)
        try:
            os.fsync(fd)
        finally:
            os.close(fd)


def _why(error: OSError) -> str:
    return error.strerror or str(error)


def atomic_write_bytes(path: str | os.PathLike, data: bytes) -> Path:
    """Write ``data`` to ``path`` atomically (temporary file, fsync, rename). Returns the path.
    A file-system failure (no room, read-only, a file where the folder should be) raises
    :class:`UtmrError` naming ``path``, with the old file, if any, untouched."""
    target = Path(path)
    try:
        target.parent.mkdir(parents=True, exist_ok=True)
    except FileExistsError:
        raise UtmrError(f"{target}: cannot write it: {target.parent} is a file, not a folder") from None
    except OSError as error:
        raise UtmrError(f"{target}: cannot create its folder {target.parent} ({_why(error)})") from None
    try:
        fd, tmp_name = tempfile.mkstemp(prefix=f".{target.name}.", suffix=".tmp", dir=target.parent)
    except OSError as error:
        raise UtmrError(f"{target}: cannot write in {target.parent} ({_why(error)})") from None
    try:
        os.fchmod(fd, 0o666 & ~_umask())  # mkstemp makes 0600; give the file ordinary permissions
        with os.fdopen(fd, "wb") as handle:
            handle.write(data)
            handle.flush()
            os.fsync(handle.fileno())
        os.replace(tmp_name, target)
    except BaseException as error:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp_name)
        if isinstance(error, OSError):
            raise UtmrError(f"{target}: cannot write it ({_why(error)}); the old file, if any, is untouched") from None
        raise
    _fsync_dir(target.parent)
    return target


def atomic_write_text(path: str | os.PathLike, text: str) -> Path:
    """Write UTF-8 ``text`` to ``path`` atomically."""
    return atomic_write_bytes(path, text.encode("utf-8"))


def atomic_write_json(path: str | os.PathLike, document: Any) -> Path:
    """Write ``document`` as indented JSON (UTF-8, trailing newline) to ``path`` atomically."""
    return atomic_write_text(path, json.dumps(document, indent=2, ensure_ascii=False) + "\n")


OUTPUT_RECORD = ".utmr-output.json"  # in every folder atomic_directory builds: what it holds


def _contents(folder: Path) -> dict[str, list[int] | None]:
    """Every file and folder under ``folder``, by path relative to it (``/``-separated): a
    file's ``[size in bytes, modification time in ns]``, None for a folder. Symbolic links are
    listed as files (their own size and time), never followed."""
    found: dict[str, list[int] | None] = {}
    for root, dirs, files in os.walk(folder):
        base = Path(root).relative_to(folder)
        for name in dirs + files:
            path = Path(root) / name
            info = path.lstat()
            is_folder = name in dirs and not path.is_symlink()
            found[(base / name).as_posix()] = None if is_folder else [info.st_size, info.st_mtime_ns]
    return found


def _fsync_tree(folder: Path) -> None:
    """Flush every file under ``folder`` to disk (whoever wrote it), then the folders."""
    for root, _dirs, files in os.walk(folder):
        for name in files:
            fd = os.open(Path(root) / name, os.O_RDONLY)
            try:
                os.fsync(fd)
            finally:
                os.close(fd)
        _fsync_dir(Path(root))


def _check_replaceable(target: Path) -> None:
    """Raise :class:`UtmrError` unless the folder ``target`` is one utmr built and nobody has
    added or changed anything in since: only such a folder may be replaced with ``force``."""
    record = target / OUTPUT_RECORD
    try:
        written = json.loads(record.read_text(encoding="utf-8"))["contents"]
        if not isinstance(written, dict):
            raise TypeError
    except (OSError, ValueError, KeyError, TypeError):
        raise UtmrError(f"{target}: folder is not empty and utmr did not write it (no readable {OUTPUT_RECORD}); "
                        "not replacing it even with --force: choose a new or empty folder") from None
    now = _contents(target)
    now.pop(OUTPUT_RECORD, None)
    foreign = sorted(path for path, info in now.items() if path not in written or written[path] != info)
    if foreign:
        listed = ", ".join(foreign[:5]) + (f" and {len(foreign) - 5} more" if len(foreign) > 5 else "")
        raise UtmrError(f"{target}: holds files utmr did not write or that were changed since ({listed}); "
                        "not replacing it even with --force: move them away or choose another folder")


def check_not_holding(target: str | os.PathLike, inputs) -> None:
    """Raise :class:`UtmrError` if the output folder ``target`` is, or holds, one of the
    ``inputs`` (paths of files or folders a command reads): replacing it would delete them."""
    out = Path(target).resolve()
    for source in inputs:
        if source is None:
            continue
        path = Path(source).resolve()
        if path == out or out in path.parents:
            raise UtmrError(f"{out}: holds the input {path}; write the output to another folder")


def check_folder_target(path: str | os.PathLike, force: bool) -> Path:
    """The absolute path of a folder :func:`atomic_directory` may build at ``path``; raises
    :class:`UtmrError` when it would refuse (see there), so a command can say so before long
    work."""
    target = Path(path).resolve()
    if target.exists() and not target.is_dir():
        raise UtmrError(f"{target}: exists and is not a folder")
    here = Path.cwd().resolve()
    if target == here or target in here.parents:
        raise UtmrError(f"{target}: is the current folder or holds it; choose a folder beside or below it")
    if target.is_dir() and any(target.iterdir()):
        if not force:
            raise UtmrError(f"{target}: folder is not empty; not overwriting (use --force to replace it)")
        _check_replaceable(target)
    return target


@contextlib.contextmanager
def atomic_directory(path: str | os.PathLike, force: bool = False) -> Iterator[Path]:
    """Build a folder under a temporary name beside ``path`` and rename it into place on success.

    Yields the temporary folder to fill (files written into it by any means are fsynced before
    the rename). If the block raises (or is interrupted), or the final rename fails, the
    temporary folder is removed and ``path`` is untouched. The finished folder records what it
    holds, with each file's size and time (:data:`OUTPUT_RECORD`, a hidden file). An existing
    non-empty ``path`` is refused unless ``force``, and even then unless it is such a folder with
    nothing added or changed in it: utmr never deletes files it did not write. The current
    folder, or one holding it, is refused.
    """
    target = check_folder_target(path, force)
    try:
        target.parent.mkdir(parents=True, exist_ok=True)
        tmp = Path(tempfile.mkdtemp(prefix=f".{target.name}.", suffix=".partial", dir=target.parent))
    except OSError as error:
        raise UtmrError(f"{target}: cannot create a folder there ({error.strerror or error})") from None
    tmp.chmod(0o777 & ~_umask())
    old = None
    try:
        yield tmp
        _fsync_tree(tmp)
        atomic_write_json(tmp / OUTPUT_RECORD, {"format": "utmr.output", "version": 1, "contents": _contents(tmp)})
        if target.exists():
            if any(target.iterdir()):  # again: something may have written there meanwhile
                if not force:
                    raise UtmrError(f"{target}: folder is not empty; not overwriting (use --force to replace it)")
                _check_replaceable(target)
            old = Path(tempfile.mkdtemp(prefix=f".{target.name}.", suffix=".old", dir=target.parent))
            os.replace(target, old)
        os.replace(tmp, target)
    except BaseException:
        if old is not None:
            if not target.exists():  # moved aside, not replaced: put it back
                os.replace(old, target)
            else:  # the move aside failed: only the empty placeholder is there
                with contextlib.suppress(OSError):
                    old.rmdir()
            old = None
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    if old is not None:
        shutil.rmtree(old, ignore_errors=True)
        if old.exists():
            warnings.warn(f"{target}: replaced, but the earlier output could not all be deleted; it is left in {old}",
                          stacklevel=3)
    _fsync_dir(target.parent)
