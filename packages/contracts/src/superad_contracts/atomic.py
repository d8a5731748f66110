"""Atomic file writes: a temporary file in the destination's own folder, flushed, then renamed over it.

Every file the project writes (scene shards and manifests, scoring scenes, baseline JSON, results
tables, run metadata, checkpoints, planner anchors) goes through ``atomic_write``, so a reader sees
either the previous complete file or the new complete file, never a prefix. The temporary file lives
in the same folder because ``os.replace`` is atomic only within one filesystem (a temp file in ``/tmp``
would be copied across filesystems and could be left truncated by a full disk or a kill).

A failed write (full disk, read-only folder, a kill) leaves the previous file untouched and removes the
temporary file; the ``OSError`` raised names the destination, not the temporary file.

This module lives in superad-contracts because every package may import it; superad-eval, which
installs alone, carries the same code as ``superad_eval.atomic`` (tests/architecture/test_vendored_copies.py).
"""

from __future__ import annotations

import contextlib
import os
import tempfile
from collections.abc import Iterator
from pathlib import Path
from typing import IO


def _umask() -> int:
    # os.umask can only be read by setting it; put it straight back.
    mask = os.umask(0)
    os.umask(mask)
    return mask


@contextlib.contextmanager
def atomic_write(path: str | Path, *, text: bool = False) -> Iterator[IO]:
    """Open a temporary sibling of ``path`` for writing; on a clean exit it replaces ``path``.

    ``text=True`` yields a UTF-8 text handle, else a binary one. The parent folder must exist. An
    exception inside the block, or while flushing, leaves ``path`` as it was and re-raises; an
    ``OSError`` is re-raised with ``filename`` set to ``path`` so the message names the file meant.
    """
    path = Path(path)
    try:
        fd, tmp_name = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    except OSError as exc:
        raise OSError(exc.errno, exc.strerror or str(exc), str(path)) from exc
    tmp = Path(tmp_name)
    try:
        with os.fdopen(fd, "w" if text else "wb", **({"encoding": "utf-8"} if text else {})) as handle:
            yield handle
            handle.flush()
            os.fsync(handle.fileno())
        # mkstemp creates the file 0600; give it the mode a plain open() would have.
        os.chmod(tmp, 0o666 & ~_umask())
        os.replace(tmp, path)
    except OSError as exc:
        tmp.unlink(missing_ok=True)
        if exc.filename is None or str(exc.filename) == tmp_name:
            raise OSError(exc.errno, exc.strerror or str(exc), str(path)) from exc
        raise
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def write_bytes_atomic(path: str | Path, data: bytes) -> None:
    """Replace ``path`` with ``data`` atomically (see ``atomic_write``)."""
    with atomic_write(path) as handle:
        handle.write(data)


def write_text_atomic(path: str | Path, text: str) -> None:
    """Replace ``path`` with the UTF-8 ``text`` atomically (see ``atomic_write``)."""
    with atomic_write(path, text=True) as handle:
        handle.write(text)
