"""Reading and writing dataset and predictions files in the layouts of schema.py, the dataset's
content hash, and the predictions builder a model answers a split with.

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
    PREDICTIONS_FORMAT,
    PREDICTIONS_SCHEMA_VERSION,
    SCENE_GROUPS,
    SCENES_FORMAT,
    SCENES_SCHEMA_VERSION,
    Field,
    check_arrays,
    check_attrs,
    check_optional,
    checkpoint_sha256_ok,
)
from grasp_bench.errors import GraspBenchError, SchemaError, SplitError

Arrays = dict[str, dict[str, np.ndarray]]


def content_hash(arrays: Arrays, groups: dict[str, tuple[Field, ...]] | None = None) -> str:
    """sha256 over every field in schema order: its name, dtype, shape and C-order bytes.
    Independent of HDF5 chunking, compression and of the order the file was written in.
    ``groups``: the layout (default the single-object dataset's)."""
    h = hashlib.sha256()
    for g, fields in (GROUPS if groups is None else groups).items():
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


def write_scenes(path: str | Path, arrays: Arrays, attrs: dict[str, Any],
                 files: Mapping[str, bytes] | None = None) -> Path:
    """Write a clutter dataset file (schema.SCENE_GROUPS), as ``write``."""
    full = {**attrs, "format": SCENES_FORMAT, "schema_version": SCENES_SCHEMA_VERSION,
            "content_hash": content_hash(arrays, SCENE_GROUPS)}
    check_arrays(arrays, SCENE_GROUPS)
    check_attrs(full, fmt=SCENES_FORMAT)
    return _write(path, arrays, full, SCENE_GROUPS, files)


def read_scenes(path: str | Path, verify: bool = False) -> tuple[Arrays, dict[str, Any]]:
    """A clutter dataset file, checked against its layout (and its content hash, with
    ``verify``), as ``read``."""
    arrays, attrs = _read(path, SCENE_GROUPS, predictions=False, fmt=SCENES_FORMAT)
    if verify:
        _check_hash(path, arrays, attrs, SCENE_GROUPS)
    return arrays, attrs


def write_layout(path: str | Path, arrays: Arrays, attrs: dict[str, Any],
                 groups: dict[str, tuple[Field, ...]]) -> Path:
    """Write a file of another declared layout (``groups``; its attributes already checked),
    atomically, as every writer here does."""
    return _write(path, arrays, attrs, groups)


def read_layout(path: str | Path, groups: dict[str, tuple[Field, ...]], fmt: str
                ) -> tuple[Arrays, dict[str, Any]]:
    """A predictions-like file of another declared layout (``groups``, format ``fmt``),
    checked against it."""
    return _read(path, groups, predictions=True, fmt=fmt)


def write_predictions(path: str | Path, arrays: Arrays, attrs: dict[str, Any]) -> Path:
    """Write a predictions file (schema.PREDICTION_GROUPS and PREDICTION_ATTRS) from whole
    arrays and attributes; ``PredictionsBuilder`` makes both from a model's answers."""
    check_arrays(arrays, PREDICTION_GROUPS)
    check_attrs(attrs, predictions=True)
    return _write(path, arrays, attrs, PREDICTION_GROUPS)


class PredictionsBuilder:
    """A model's answers for one split of one dataset file, written as a predictions.h5.

    Opened on the dataset and the split, it fills the root attributes itself (the dataset's
    name, version and content hash, the split, the model, the versions). ``add`` takes one
    cloud's ranked grasps and, where the model has them, its class scores and per-point
    outputs; ``write`` writes the file atomically once every cloud of the split is answered.
    The class scores and the per-point outputs are optional (schema.PREDICTION_OPTIONAL):
    given for every cloud or for none, and what is not given is scored as not given.

    Parameters
    ----------
    dataset : the dataset file answered (its content hash is checked, once a process).
    split : train, test or novel.
    model : the model's name, as the score and the leaderboard show it.

    Attributes
    ----------
    clouds : (n,) int64, the rows (``cloud_index``) of the split's clouds, ascending: what
        ``add`` must be called for, once each.
    """

    def __init__(self, dataset: str | Path, split: str, model: str,
                 checkpoint_sha256: str | None = None):
        import h5py

        self.dataset = Path(dataset)
        content = verified(self.dataset)
        attrs = read_attrs(self.dataset)
        with h5py.File(self.dataset, "r") as f:
            splits = f["clouds/split"][()].astype(str)
        self.clouds: np.ndarray = np.flatnonzero(splits == split)
        if len(self.clouds) == 0:
            raise SplitError(f"{self.dataset}: no clouds in split {split!r}; it has "
                             f"{', '.join(sorted(set(splits.tolist())))}")
        if not isinstance(model, str) or not model.strip():
            raise GraspBenchError("a predictions file needs the model's name (a non-empty "
                                  "string)")
        from grasp_bench import __version__

        self.split = split
        self._rows = set(self.clouds.tolist())
        self.attrs: dict[str, Any] = {
            "format": PREDICTIONS_FORMAT, "schema_version": PREDICTIONS_SCHEMA_VERSION,
            "dataset_name": attrs["dataset_name"], "dataset_version": attrs["dataset_version"],
            "dataset_content_hash": content, "split": split, "model": model,
            "grasp_bench_version": __version__}
        self.attrs.update(checkpoint_attr(checkpoint_sha256))
        self._answers: dict[int, tuple[dict[str, Any], dict[str, Any]]] = {}
        self._given: dict[str, bool] = {}

    def add(self, cloud_index: int, position: Any, quaternion: Any, width: Any, score: Any,
            *, class_scores: Any = None, predicted_class: int | None = None,
            point_quaternion: Any = None, point_width: Any = None,
            point_fitness: Any = None) -> None:
        """Answer cloud ``cloud_index`` (a row of ``clouds``) with its k >= 1 grasps, best
        first (rank 0 is the one the scorer executes and checks).

        Parameters
        ----------
        position : (k, 3) float, grasp frame origin (the gap's centre), world frame, metres.
        quaternion : (k, 4) float, grasp rotation (w, x, y, z), unit, world frame.
        width : (k,) float, opening, metres, within the stroke (0-0.14).
        score : (k,) float, the model's score of each grasp.
        class_scores : (8,) float, a score per class (higher: more likely), or None.
        predicted_class : the class id; None: the highest of ``class_scores``.
        point_quaternion, point_width, point_fitness : (1024, 4), (1024,), (1024,) float:
            per-point grasp rotation, opening (m) and fitness in [0, 1] for the cloud's
            points in the dataset's order; all three or none.
        """
        r = int(cloud_index)
        where = f"cloud {r} of split {self.split}"
        if r not in self._rows:
            raise SplitError(f"{self.dataset}: cloud {r} is not in split {self.split}; answer "
                             "the rows of PredictionsBuilder.clouds")
        if r in self._answers:
            raise SplitError(f"{self.dataset}: {where} answered twice; add each cloud once")
        if predicted_class is not None and class_scores is None:
            raise GraspBenchError(f"{where}: predicted_class needs class_scores")
        if class_scores is not None and predicted_class is None:
            predicted_class = int(np.argmax(class_scores))
        given = {"classes": {"class_scores": class_scores, "predicted_class": predicted_class},
                 "per_point": {"point_quaternion": point_quaternion,
                               "point_width": point_width, "point_fitness": point_fitness}}
        cloud: dict[str, Any] = {"cloud_index": r}
        for name, values in given.items():
            self._check_given(where, name, values)
            cloud.update({k: v for k, v in values.items() if v is not None})
        grasps = {"position": position, "quaternion": quaternion, "width": width,
                  "score": score}
        k = len(np.atleast_1d(np.asarray(width)))
        for f in PREDICTION_GROUPS["grasps"]:
            if f.name in grasps and np.shape(grasps[f.name]) != (k, *f.shape):
                raise SchemaError(f"{where}: grasps' {f.name} is shaped "
                                  f"{np.shape(grasps[f.name])}, not {(k, *f.shape)} (k = "
                                  f"{k} grasps, best first)")
        if k == 0:
            raise SchemaError(f"{where}: no grasps; every cloud needs at least one")
        # Only an answer that passed every check sets what the file gives.
        for name, values in given.items():
            self._given.setdefault(name, values[next(iter(values))] is not None)
        # Copies in the file's dtypes: the caller may reuse its arrays.
        dtypes = {g: {f.name: f.dtype for f in fs} for g, fs in PREDICTION_GROUPS.items()}
        grasps.update(cloud_index=np.full(k, r), rank=np.arange(k))
        self._answers[r] = ({n: np.array(v, dtype=dtypes["clouds"][n]) for n, v in cloud.items()},
                            {n: np.array(v, dtype=dtypes["grasps"][n]) for n, v in grasps.items()})

    def _check_given(self, where: str, name: str, values: dict[str, Any]) -> None:
        """Refuse an optional set given in part, in the wrong shape, or given for some clouds
        and not others."""
        have = [v is not None for v in values.values()]
        if any(have) and not all(have):
            raise SchemaError(f"{where}: {', '.join(values)} come together (all or none)")
        if self._given.get(name, all(have)) != all(have):
            raise SchemaError(f"{where}: {name} {'given' if all(have) else 'not given'}, "
                              f"unlike the clouds before it; give them for every cloud or "
                              "none")
        fields = {f.name: f for f in PREDICTION_GROUPS["clouds"]}
        for k, v in values.items():
            if v is not None and np.shape(v) != fields[k].shape:
                raise SchemaError(f"{where}: {k} is shaped {np.shape(v)}, not "
                                  f"{fields[k].shape}")

    def write(self, path: str | Path) -> Path:
        """Write the predictions file (to ``path.part``, renamed when complete) once every
        cloud of the split is answered; returns the path."""
        missing = [int(r) for r in self.clouds if int(r) not in self._answers]
        if missing:
            shown = ", ".join(map(str, missing[:5])) + (", ..." if len(missing) > 5 else "")
            raise SplitError(f"{path}: {len(missing)} of the {len(self.clouds)} clouds of split "
                             f"{self.split} unanswered (clouds [{shown}]); add every cloud of "
                             "PredictionsBuilder.clouds before writing")
        answers = [self._answers[int(r)] for r in self.clouds]
        arrays: Arrays = {"clouds": {}, "grasps": {}}
        for f in PREDICTION_GROUPS["clouds"]:
            if f.name in answers[0][0]:
                arrays["clouds"][f.name] = np.asarray(
                    [a[0][f.name] for a in answers], dtype=f.dtype).reshape(-1, *f.shape)
        for f in PREDICTION_GROUPS["grasps"]:
            arrays["grasps"][f.name] = np.concatenate(
                [a[1][f.name] for a in answers]).reshape(-1, *f.shape)
        return write_predictions(path, arrays, self.attrs)


def checkpoint_attr(sha256: str | None) -> dict[str, str]:
    """The ``checkpoint_sha256`` root attribute of a predictions file (none for None)."""
    if sha256 is None:
        return {}
    if not checkpoint_sha256_ok(sha256):
        raise GraspBenchError(f"checkpoint_sha256 {sha256!r} is not a sha256 (64 lowercase "
                              "hex digits); pass grasp_bench.files.file_sha256(CHECKPOINT)")
    return {"checkpoint_sha256": sha256}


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
                    if fd.name not in arrays[g]:  # an optional set the file leaves out
                        continue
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
    longer match its recorded ``content_hash`` is refused (a fraction of the time reading
    takes: docs/measurements/2026-12-21-speed.md#reading-and-checking-a-file)."""
    arrays, attrs = _read(path, GROUPS, predictions=False)
    if verify:
        _check_hash(path, arrays, attrs, GROUPS)
    return arrays, attrs


def _check_hash(path: str | Path, arrays: Arrays, attrs: dict[str, Any],
                groups: dict[str, tuple[Field, ...]]) -> None:
    found = content_hash(arrays, groups)
    if found != attrs["content_hash"]:
        raise SchemaError(
            f"{path}: its arrays do not match its content_hash (recorded "
            f"{str(attrs['content_hash'])[:12]}, computed {found[:12]}): the file was "
            "changed after it was written; download or generate it again")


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
    from grasp_bench.memory import too_large

    reason = too_large(int(ds.shape[0]), f"{where}bytes")
    if reason:
        raise SchemaError(reason)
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


def file_format(path: str | Path) -> str | None:
    """A file's ``format`` root attribute when it is a string (None otherwise: the readers
    then say what is wrong with the file)."""
    fmt = read_attrs(path).get("format")
    return fmt if isinstance(fmt, str) else None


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


def _link_kind(link: Any) -> str:
    return {"SoftLink": "a soft link", "ExternalLink": "an external link"}.get(
        type(link).__name__, "a link")


def _check_structure(f: Any, path: Path, groups: dict[str, tuple[Field, ...]]) -> None:
    """Refuse, from the file's metadata alone (nothing read yet), any structure but the
    layout's: unknown or missing root entries, links (soft, external: what they point at is
    not covered by the file's sha256), groups and datasets swapped, scalars, virtual or
    externally stored data, dtypes and shapes the layout does not have, disagreeing row
    counts, an optional set of fields given in part, and more data declared than this
    machine could hold."""
    import h5py

    optional = {FILES_GROUP} if groups is GROUPS or groups is SCENE_GROUPS else set()
    unknown = sorted(set(f.keys()) - set(groups) - optional)
    if unknown:
        raise SchemaError(f"{path}: the file's root holds {unknown}, which the layout does not "
                          f"know (it has only {sorted(groups)}/); write it with grasp_bench's "
                          "h5io")
    present: dict[str, set[str]] = {}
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
        present[g] = {fd.name for fd in fields if grp.get(fd.name, getlink=True) is not None}
    check_optional(present, groups, f"{path}: ")
    total = 0
    for g, fields in groups.items():
        rows = None
        for fd in fields:
            if fd.name not in present[g]:
                continue
            where = f"{path}: {g}/{fd.name}"
            ds = _checked_dataset(f[g], fd, where, g)
            if rows is not None and ds.shape[0] != rows:
                raise SchemaError(f"{where} has {ds.shape[0]} rows, the group {rows}")
            rows = ds.shape[0]
            total += int(np.prod(ds.shape, dtype=np.float64) * ds.dtype.itemsize)
    if optional & set(f.keys()):
        _check_files(f, path)
    from grasp_bench.memory import too_large

    reason = too_large(total, f"{path}: its arrays")
    if reason:
        raise SchemaError(reason)


def _checked_dataset(grp: Any, fd: Field, where: str, g: str) -> Any:
    """Field ``fd`` of group ``grp`` after checking it from its metadata: a dataset stored in
    the file, of rows of the layout's dtype and shape."""
    import h5py

    link = grp.get(fd.name, getlink=True)
    if not isinstance(link, h5py.HardLink):
        raise SchemaError(f"{where} is {_link_kind(link)}; store the data in the file itself")
    ds = grp[fd.name]
    if not isinstance(ds, h5py.Dataset):
        raise SchemaError(f"{where} is a group where the layout has a dataset")
    if ds.shape is None or len(ds.shape) == 0:
        raise SchemaError(f"{where} is a scalar; the layout has one row a {g[:-1]} of shape "
                          f"{fd.shape}")
    if ds.is_virtual or ds.external:
        raise SchemaError(f"{where} keeps its data outside the file; store it in the file "
                          "itself")
    if ds.dtype != np.dtype(fd.dtype) or ds.shape[1:] != fd.shape:
        raise SchemaError(f"{where} is {ds.dtype} {ds.shape[1:]}, the layout says {fd.dtype} "
                          f"{fd.shape}")
    return ds


def _read(path: str | Path, groups: dict[str, tuple[Field, ...]], predictions: bool,
          fmt: str | None = None) -> tuple[Arrays, dict[str, Any]]:
    import h5py

    path = Path(path)
    if not path.is_file():
        raise GraspBenchError(f"{path}: no such dataset file")
    try:
        with h5py.File(path, "r") as f:
            attrs = {k: _plain(v) for k, v in f.attrs.items()}
            check_attrs(attrs, predictions, fmt)
            _check_structure(f, path, groups)
            arrays: Arrays = {g: {fd.name: f[g][fd.name][()] for fd in fields
                                  if fd.name in f[g]} for g, fields in groups.items()}
    except SchemaError:
        raise
    except MemoryError:
        raise GraspBenchError(f"{path}: its arrays do not fit in the memory this process may "
                              "allocate; free memory or raise the limit") from None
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
