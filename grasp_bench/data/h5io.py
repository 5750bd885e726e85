"""Reading and writing dataset files in the layout of schema.py, and their content hash.

A file is written to ``PATH.part`` and renamed when complete, so the output path never
holds a half-written file.
"""

from __future__ import annotations

import hashlib
import json
import os
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from grasp_bench.data.schema import (
    FILES_GROUP,
    GROUPS,
    PREDICTION_GROUPS,
    Field,
    check_arrays,
    check_attrs,
)
from grasp_bench.errors import GraspBenchError, SchemaError

Arrays = dict[str, dict[str, np.ndarray]]


def content_hash(arrays: Arrays) -> str:
    """sha256 over every field in schema order: its name, dtype, shape and C-order bytes.
    Independent of HDF5 chunking, compression and of the order the file was written in."""
    h = hashlib.sha256()
    for g, fields in GROUPS.items():
        for f in fields:
            a = np.ascontiguousarray(arrays[g][f.name])
            h.update(f"{g}/{f.name}|{a.dtype.str}|{a.shape}|".encode())
            h.update(a.tobytes())
    return h.hexdigest()


def write(path: str | Path, arrays: Arrays, attrs: dict[str, Any],
          files: Mapping[str, bytes] | None = None) -> Path:
    """Write a dataset file; ``attrs`` gets its ``content_hash`` added, ``files`` (name ->
    bytes) go to FILES_GROUP. Returns the path."""
    full = {**attrs, "content_hash": content_hash(arrays)}
    check_arrays(arrays)
    check_attrs(full)
    return _write(path, arrays, full, GROUPS, files)


def write_predictions(path: str | Path, arrays: Arrays, attrs: dict[str, Any]) -> Path:
    """Write a predictions file (schema.PREDICTION_GROUPS and PREDICTION_ATTRS)."""
    check_arrays(arrays, PREDICTION_GROUPS)
    check_attrs(attrs, predictions=True)
    return _write(path, arrays, attrs, PREDICTION_GROUPS)


def read_predictions(path: str | Path) -> tuple[Arrays, dict[str, Any]]:
    """A predictions file, checked against its layout."""
    return _read(path, PREDICTION_GROUPS, predictions=True)


def _write(path: str | Path, arrays: Arrays, full: dict[str, Any],
           groups: dict[str, tuple[Field, ...]], files: Mapping[str, bytes] | None = None
           ) -> Path:
    import h5py

    path = Path(path)
    part = path.with_name(path.name + ".part")
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        with h5py.File(part, "w") as f:
            for k, v in full.items():
                f.attrs[k] = v
            for g, fields in groups.items():
                grp = f.create_group(g)
                for fd in fields:
                    a = arrays[g][fd.name]
                    grp.create_dataset(fd.name, data=a, chunks=True if a.size else None)
            if files:
                _write_files(f, files)
        os.replace(part, path)
    except OSError as exc:
        part.unlink(missing_ok=True)
        raise GraspBenchError(f"cannot write {path}: {exc.strerror or exc}") from None
    return path


def read(path: str | Path, verify: bool = False) -> tuple[Arrays, dict[str, Any]]:
    """All arrays and root attributes of a dataset file, checked against the schema; with
    ``verify``, the content hash is recomputed from the arrays and a file whose arrays no
    longer match its recorded ``content_hash`` is refused (about 0.3 s on the thesis
    dataset's 130 MB, after 0.7 s of reading)."""
    arrays, attrs = _read(path, GROUPS, predictions=False)
    if verify:
        found = content_hash(arrays)
        if found != attrs["content_hash"]:
            raise SchemaError(
                f"{path}: its arrays do not match its content_hash (recorded "
                f"{str(attrs['content_hash'])[:12]}, computed {found[:12]}): the file was "
                "changed after it was written; download or generate it again")
    return arrays, attrs


def _write_files(f: Any, files: Mapping[str, bytes]) -> None:
    index, offset = [], 0
    for name in sorted(files):
        index.append([name, offset, len(files[name])])
        offset += len(files[name])
    blob = np.frombuffer(b"".join(files[str(row[0])] for row in index), dtype=np.uint8)
    grp = f.create_group(FILES_GROUP)
    grp.create_dataset("bytes", data=blob, compression="gzip", compression_opts=6,
                       chunks=True if blob.size else None)
    grp.attrs["index"] = json.dumps(index)


def read_files(path: str | Path) -> dict[str, bytes] | None:
    """The files a dataset file carries (FILES_GROUP), name -> bytes; None when it carries
    none (files made before them, real captures). A group that is not in that layout is
    refused (SchemaError); what the files hold is checked by their reader."""
    import h5py

    path = Path(path)
    try:
        with h5py.File(path, "r") as f:
            if FILES_GROUP not in f:
                return None
            ds, index = _check_files(f, path)
            blob = ds[()].tobytes() if ds.size else b""
    except SchemaError:
        raise
    except (OSError, KeyError, ValueError, TypeError, RuntimeError) as exc:
        raise GraspBenchError(f"{path}: not a readable HDF5 file ({type(exc).__name__})"
                              ) from None
    return {name: blob[start:start + size] for name, start, size in index}


def _check_files(f: Any, path: Path) -> tuple[Any, list[tuple[str, int, int]]]:
    """FILES_GROUP's dataset and index after checking them from the metadata."""
    import h5py

    where = f"{path}: {FILES_GROUP}/"
    link = f.get(FILES_GROUP, getlink=True)
    if not isinstance(link, h5py.HardLink):
        raise SchemaError(f"{where} is {_link_kind(link)}; store the data in the file itself")
    grp = f[FILES_GROUP]
    if not isinstance(grp, h5py.Group) or set(grp.keys()) != {"bytes"}:
        raise SchemaError(f"{where} must be a group holding only the dataset 'bytes'")
    if not isinstance(grp.get("bytes", getlink=True), h5py.HardLink):
        raise SchemaError(f"{where}bytes is a link; store the data in the file itself")
    ds = grp["bytes"]
    if (not isinstance(ds, h5py.Dataset) or ds.dtype != np.uint8 or ds.shape is None
            or len(ds.shape) != 1 or ds.is_virtual or ds.external):
        raise SchemaError(f"{where}bytes must be one uint8 row of bytes stored in the file")
    if ds.shape[0] > _max_bytes():
        raise SchemaError(f"{where}bytes declares more than this machine's memory can hold")
    try:
        raw = _plain(grp.attrs["index"])
        index: list[Any] = json.loads(raw) if isinstance(raw, str) else []
    except (KeyError, ValueError):
        index = []
    ok = isinstance(index, list) and bool(index) and all(
        isinstance(row, list) and len(row) == 3 and isinstance(row[0], str)
        and all(isinstance(v, int) and not isinstance(v, bool) and v >= 0 for v in row[1:])
        and row[1] + row[2] <= ds.shape[0] for row in index)
    if not ok or len({row[0] for row in index}) != len(index):
        raise SchemaError(f"{where} has no valid 'index' attribute (JSON [[name, offset, "
                          "size], ...] within its bytes, names unique)")
    return ds, [(str(n), int(a), int(b)) for n, a, b in index]


def read_attrs(path: str | Path) -> dict[str, Any]:
    """The root attributes of a dataset or predictions file, as plain values (unchecked:
    ``read`` checks the whole file)."""
    import h5py

    path = Path(path)
    if not path.is_file():
        raise GraspBenchError(f"{path}: no such dataset file")
    try:
        with h5py.File(path, "r") as f:
            return {k: _plain(v) for k, v in f.attrs.items()}
    except (OSError, KeyError, ValueError, TypeError, RuntimeError) as exc:
        raise GraspBenchError(f"{path}: not a readable HDF5 file ({type(exc).__name__})"
                              ) from None


_VERIFIED: dict[tuple[str, int, int], str] = {}


def verified(path: str | Path) -> str:
    """The content hash of a dataset file after recomputing it (see ``read``), remembered
    for the file's path, size and modification time so that a process checks a file once."""
    p = Path(path)
    try:
        st = p.stat()
    except OSError:
        raise GraspBenchError(f"{p}: no such dataset file") from None
    key = (str(p.resolve()), st.st_size, st.st_mtime_ns)
    if key not in _VERIFIED:
        _VERIFIED[key] = read(p, verify=True)[1]["content_hash"]
    return _VERIFIED[key]


#: The most bytes a file's arrays may declare, against the machine's memory: a damaged
#: file can declare 10^9 rows while holding none, and reading it would exhaust the memory.
def _max_bytes() -> int:
    try:
        return os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES") // 2
    except (ValueError, OSError, AttributeError):  # pragma: no cover - not POSIX
        return 8 << 30


def _link_kind(link: Any) -> str:
    return {"SoftLink": "a soft link", "ExternalLink": "an external link"}.get(
        type(link).__name__, "a link")


def _check_structure(f: Any, path: Path, groups: dict[str, tuple[Field, ...]]) -> None:
    """Refuse, from the file's metadata alone (nothing read yet), any structure but the
    layout's: unknown or missing root entries, links (soft, external: what they point at is
    not covered by the file's sha256), groups and datasets swapped, scalars, virtual or
    externally stored data, dtypes and shapes the layout does not have, disagreeing row
    counts, and more data declared than this machine could hold."""
    import h5py

    optional = {FILES_GROUP} if groups is GROUPS else set()
    unknown = sorted(set(f.keys()) - set(groups) - optional)
    if unknown:
        raise SchemaError(f"{path}: the file's root holds {unknown}, which the layout does not "
                          f"know (it has only {sorted(groups)}/); write it with grasp_bench's "
                          "h5io")
    total = 0
    for g, fields in groups.items():
        link = f.get(g, getlink=True)
        if link is None:
            raise SchemaError(f"{path}: group {g}/ is missing")
        if not isinstance(link, h5py.HardLink):
            raise SchemaError(f"{path}: {g}/ is {_link_kind(link)}; store the data in the file "
                              "itself")
        grp = f[g]
        if not isinstance(grp, h5py.Group):
            raise SchemaError(f"{path}: {g} is a dataset where the layout has a group")
        extra = sorted(set(grp.keys()) - {fd.name for fd in fields})
        if extra:
            raise SchemaError(f"{path}: {g}/ has fields the layout does not know: {extra}")
        rows = None
        for fd in fields:
            where = f"{path}: {g}/{fd.name}"
            link = grp.get(fd.name, getlink=True)
            if link is None:
                raise SchemaError(f"{where} is missing")
            if not isinstance(link, h5py.HardLink):
                raise SchemaError(f"{where} is {_link_kind(link)}; store the data in the file "
                                  "itself")
            ds = grp[fd.name]
            if not isinstance(ds, h5py.Dataset):
                raise SchemaError(f"{where} is a group where the layout has a dataset")
            if ds.shape is None or len(ds.shape) == 0:
                raise SchemaError(f"{where} is a scalar; the layout has one row a "
                                  f"{g[:-1]} of shape {fd.shape}")
            if ds.is_virtual or ds.external:
                raise SchemaError(f"{where} keeps its data outside the file; store it in the "
                                  "file itself")
            if ds.dtype != np.dtype(fd.dtype) or ds.shape[1:] != fd.shape:
                raise SchemaError(f"{where} is {ds.dtype} {ds.shape[1:]}, the layout says "
                                  f"{fd.dtype} {fd.shape}")
            if rows is not None and ds.shape[0] != rows:
                raise SchemaError(f"{where} has {ds.shape[0]} rows, the group {rows}")
            rows = ds.shape[0]
            total += int(np.prod(ds.shape, dtype=np.float64) * ds.dtype.itemsize)
    if optional & set(f.keys()):
        _check_files(f, path)
    if total > _max_bytes():
        raise SchemaError(f"{path}: its arrays declare {total / 2**30:.3g} GiB, more than this "
                          "machine's memory can hold; the file is damaged or not one of ours")


def _read(path: str | Path, groups: dict[str, tuple[Field, ...]], predictions: bool
          ) -> tuple[Arrays, dict[str, Any]]:
    import h5py

    path = Path(path)
    if not path.is_file():
        raise GraspBenchError(f"{path}: no such dataset file")
    try:
        with h5py.File(path, "r") as f:
            attrs = {k: _plain(v) for k, v in f.attrs.items()}
            check_attrs(attrs, predictions)
            _check_structure(f, path, groups)
            arrays: Arrays = {g: {fd.name: f[g][fd.name][()] for fd in fields}
                              for g, fields in groups.items()}
    except SchemaError:
        raise
    except (OSError, KeyError, ValueError, TypeError, RuntimeError) as exc:
        raise GraspBenchError(f"{path}: not a readable HDF5 file "
                              f"({str(exc).splitlines()[0] if str(exc) else type(exc).__name__})"
                              ) from None
    check_arrays(arrays, groups)
    return arrays, attrs


def _plain(v: Any) -> Any:
    """An HDF5 attribute as a plain Python value (str, int, float)."""
    if isinstance(v, bytes):
        return v.decode(errors="replace")  # not UTF-8: kept readable, then checked
    if isinstance(v, np.generic):
        return v.item()
    return v


def config_of(attrs: dict[str, Any]) -> dict[str, Any]:
    """The generate config recorded in a file's attributes."""
    data: dict[str, Any] = json.loads(attrs["config_json"])
    return data
