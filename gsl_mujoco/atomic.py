"""Files that hold either their old or their new content, never a partial one: written to a temp file
beside the target, fsynced, then renamed over it (checkpoints, progress logs, benchmark JSON)."""
from __future__ import annotations

import json
import os
import tempfile
from pathlib import Path
from typing import Callable


def atomic_write(path, write: Callable, mode: str = "w") -> None:
    """Call write(f) on a temp file opened with `mode`, fsync it and os.replace it onto `path`."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, mode) as f:
            write(f)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise
    if hasattr(os, "O_DIRECTORY"):  # make the rename itself durable
        dir_fd = os.open(path.parent, os.O_DIRECTORY)
        try:
            os.fsync(dir_fd)
        finally:
            os.close(dir_fd)


def atomic_write_json(path, data: dict) -> None:
    """`data` as indented JSON with sorted keys, atomically."""
    atomic_write(path, lambda f: json.dump(data, f, indent=2, sort_keys=True))
