"""Files: every result is written to a temporary name in the target's folder and renamed
into place (DESIGN contract 8), so an interrupted write never leaves a half file where a
good one was, nor a half file under the final name. The file gets the mode the user's umask
gives a new file (as ``open`` would), and temporary files that a killed writer left behind
are removed by the next write of the same target."""

from __future__ import annotations

import contextlib
import json
import os
import tempfile
import time
from pathlib import Path

STALE_PART_S = 600.0  # [s] a temporary file untouched this long belongs to a writer that died


def _file_mode() -> int:
    """The mode a new file gets under the process's umask (0o666 & ~umask)."""
    mask = os.umask(0)
    os.umask(mask)
    return 0o666 & ~mask


def _remove_stale_parts(path: Path) -> None:
    """Delete ``.NAME.*.part`` files next to ``path`` not modified for :data:`STALE_PART_S`."""
    now = time.time()
    for part in path.parent.glob(f".{path.name}.*.part"):
        with contextlib.suppress(OSError):
            if now - part.stat().st_mtime > STALE_PART_S:
                part.unlink()


def check_writable(path) -> None:
    """Raise ``OSError`` naming ``path`` unless a file can be written there (its folder is
    created if missing); for checking an output path before a long computation."""
    path = Path(path)
    if path.is_dir():
        raise IsADirectoryError(f"{path}: is a folder; give a file name")
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".part", dir=path.parent)
    except OSError as e:
        raise OSError(f"{path}: cannot write here ({e.strerror or e})") from None
    os.close(fd)
    os.unlink(tmp)


@contextlib.contextmanager
def atomic_path(path):
    """Yield a temporary path next to ``path``; on success it is flushed to disk and
    renamed to ``path``; on an exception it is removed and ``path`` is untouched."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    _remove_stale_parts(path)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".part", dir=path.parent)
    os.close(fd)
    try:
        yield Path(tmp)
        with open(tmp, "rb") as f:
            os.fsync(f.fileno())
        os.chmod(tmp, _file_mode())  # mkstemp makes 0600 whatever the umask
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        raise


def write_json(path, obj) -> None:
    """Write ``obj`` as indented JSON, atomically."""
    with atomic_path(path) as tmp:
        tmp.write_text(json.dumps(obj, indent=2, sort_keys=False) + "\n")


def write_text(path, text: str) -> None:
    with atomic_path(path) as tmp:
        tmp.write_text(text)
