"""Files that are whole or absent.

Every file granplug writes goes first to a temporary name in its own folder and is renamed
into place once it is complete (a rename within a folder is atomic), so a file under its final
name is never a half-written one: a run killed, or a disk that fills up, while an output is
written leaves the previous file or none, never a truncated one. Plugins that write files can
do the same with :func:`atomic_path`.
"""

from __future__ import annotations

import contextlib
import os
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path


@contextmanager
def atomic_path(path: str | os.PathLike) -> Iterator[Path]:
    """A temporary path beside ``path`` (same folder and suffix, so writers that go by the
    suffix pick the right format) to write to; when the block ends without an exception it is
    flushed to disk and renamed to ``path``, otherwise removed.

    >>> with atomic_path("out/metrics.json") as tmp:   # doctest: +SKIP
    ...     tmp.write_text("{}")
    """
    path = Path(path)
    tmp = path.with_name(f".{path.stem}.{os.getpid()}.tmp{path.suffix}")
    try:
        yield tmp
        fd = os.open(tmp, os.O_RDONLY)
        try:
            os.fsync(fd)  # the data is on disk before the name points to it
        finally:
            os.close(fd)
        os.replace(tmp, path)
    finally:
        # gone already after the rename; on a read-only file system removing a file that was
        # never made fails too, and must not hide the error that stopped the write
        with contextlib.suppress(OSError):
            tmp.unlink(missing_ok=True)


def write_text(path: str | os.PathLike, text: str) -> None:
    """Write ``text`` (UTF-8) to ``path`` through :func:`atomic_path`."""
    with atomic_path(path) as tmp:
        tmp.write_text(text, encoding="utf-8")
