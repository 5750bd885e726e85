"""Files written whole or not at all, and their sha256."""

from __future__ import annotations

import hashlib
import json
import math
import os
from pathlib import Path
from typing import Any


def write_atomic(path: str | Path, data: bytes | str) -> str:
    """Write ``data`` to ``path`` through ``path.part`` and a rename; return its sha256 (hex).
    The part file is removed on any failure, an interrupt included."""
    from grasp_bench.errors import GraspBenchError

    path = Path(path)
    raw = data.encode() if isinstance(data, str) else data
    part = path.with_name(path.name + ".part")
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        with part.open("wb") as fh:
            fh.write(raw)
            fh.flush()
            os.fsync(fh.fileno())
        part.replace(path)
    except OSError as exc:
        part.unlink(missing_ok=True)
        raise GraspBenchError(f"{path}: cannot be written ({exc.strerror or exc})") from None
    except BaseException:
        part.unlink(missing_ok=True)
        raise
    return hashlib.sha256(raw).hexdigest()


def file_sha256(path: str | Path) -> str:
    """sha256 (hex) of a file's bytes."""
    h = hashlib.sha256()
    with Path(path).open("rb") as fh:
        for chunk in iter(lambda: fh.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def _finite_or_null(value: Any) -> Any:
    """``value`` with every NaN or infinite float replaced by None, recursively."""
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, dict):
        return {k: _finite_or_null(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_finite_or_null(v) for v in value]
    return value


def json_text(data: Any, indent: int | None = 1, sort_keys: bool = False) -> str:
    """``data`` as valid JSON (RFC 8259 has no NaN): a figure that is not defined (NaN, an
    infinity) is written as null, never as a bare ``NaN`` that strict readers refuse."""
    return json.dumps(_finite_or_null(data), indent=indent, sort_keys=sort_keys,
                      allow_nan=False)


#: The largest text input read whole (a preset, a registry, a score or loop result): 256 MB.
MAX_TEXT_BYTES = 256 * 1024 * 1024


def regular_file(path: str | Path, what: str = "file") -> Path:
    """``path``, refused unless it is a regular file: a FIFO or a device (``/dev/zero``)
    would block or never end a read. GraspBenchError names what was expected."""
    import stat

    from grasp_bench.errors import GraspBenchError

    p = Path(path)
    try:
        mode = p.stat().st_mode
    except FileNotFoundError:
        raise GraspBenchError(f"{p}: no such {what}") from None
    except OSError as exc:
        raise GraspBenchError(f"{p}: cannot be read ({exc.strerror or exc})") from None
    if not stat.S_ISREG(mode):
        kind = ("a folder" if stat.S_ISDIR(mode) else "a pipe" if stat.S_ISFIFO(mode)
                else "a device" if stat.S_ISCHR(mode) or stat.S_ISBLK(mode) else "not a file")
        raise GraspBenchError(f"{p}: {kind}, not a regular file; give a {what} on disk")
    return p


def read_bytes_capped(path: str | Path, what: str = "file",
                      limit: int = MAX_TEXT_BYTES) -> bytes:
    """A regular file's bytes, refused (one line) when it is larger than ``limit``."""
    from grasp_bench.errors import GraspBenchError

    p = regular_file(path, what)
    with p.open("rb") as fh:
        data = fh.read(limit + 1)
    if len(data) > limit:
        raise GraspBenchError(f"{p}: larger than {limit:,} bytes, more than any {what} "
                              "grasp_bench reads")
    return data
