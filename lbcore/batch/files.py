"""Files written whole or not at all: a temporary file in the target folder, then a rename."""

from __future__ import annotations

import json
import os
import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import IO, Any

__all__ = ["atomic_write", "write_json"]


def atomic_write(path: str | Path, write: Callable[[IO[bytes]], None]) -> None:
    """Write ``path`` through ``write(file)`` so that readers see the old or the new file.

    The bytes go to a temporary file in the same folder, are flushed to disk, and the
    file is renamed over ``path`` (atomic on POSIX). If ``write`` raises, or the disk is
    full, the temporary file is removed and ``path`` is untouched.

    Raises
    ------
    OSError
        If the folder is not writable or the disk is full.
    """
    target = Path(path)
    fd, tmp = tempfile.mkstemp(prefix=f".{target.name}.", suffix=".part", dir=target.parent)
    try:
        with os.fdopen(fd, "wb") as f:
            write(f)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, target)
    except BaseException:
        try:
            os.unlink(tmp)
        except FileNotFoundError:
            pass
        raise


def write_json(path: str | Path, document: Any) -> None:
    """Write a JSON document atomically (strict JSON: a NaN raises ``ValueError``)."""
    data = json.dumps(document, indent=1, allow_nan=False, sort_keys=True).encode()
    atomic_write(path, lambda f: f.write(data + b"\n"))
