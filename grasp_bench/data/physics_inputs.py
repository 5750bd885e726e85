"""What a physics trial reads of a dataset's objects, checked and recorded: the mesh and the
collision file, mass, friction, centre of mass, extents (inertia). The dataset's content hash
covers each object's mesh sha256, mass and friction; the rest lies in the catalogue (the one
the file carries, or ``--catalogue DIR``), outside it. ``physics_inputs`` refuses a catalogue
that disagrees with the hashed fields or whose files are not the ones its manifest records,
and returns a sha256 over everything else, which a score records beside the content hash, so
that two scores with different physics cannot pass for the same benchmark."""

from __future__ import annotations

import hashlib
import json
import math
from collections.abc import Mapping
from typing import Any

import numpy as np

from grasp_bench.errors import ConfigError
from grasp_bench.objects.catalogue import Catalogue, ObjectEntry

#: The manifest fields a trial reads (simulation/physics.add_object and its inertia).
PHYSICS_FIELDS = ("sha256", "collision_sha256", "mass", "friction", "rolling_friction",
                  "spinning_friction", "center_mass", "extents", "volume", "density", "shell")


def physics_inputs(catalogue: Catalogue, objects: Mapping[str, np.ndarray]) -> dict[str, str]:
    """Check the catalogue against a dataset's ``objects`` group and return what a score
    records: ``catalogue_manifest_sha256`` and ``physics_sha256`` (over every object's
    PHYSICS_FIELDS, in the dataset's order). A ConfigError, one line, where an object is
    missing, its mesh, mass or friction differs from the dataset's, a number is not finite
    or out of range, or a mesh or collision file is not the one the manifest records."""
    how = "pass --catalogue with the catalogue the dataset was made from, or download it again"
    rows = []
    for k, raw in enumerate(objects["name"]):
        name = raw.decode() if isinstance(raw, bytes) else str(raw)
        e = catalogue.entry(name)
        _check_hashed(e, objects, k, how)
        _check_ranges(e, how)
        _check_files(catalogue, e, how)
        rows.append([name] + [_plain(getattr(e, f)) for f in PHYSICS_FIELDS])
    blob = json.dumps(rows, sort_keys=True, separators=(",", ":")).encode()
    return {"catalogue_manifest_sha256": _sha(catalogue.root / "manifest.json"),
            "physics_sha256": hashlib.sha256(blob).hexdigest()}


def _check_hashed(e: ObjectEntry, objects: Mapping[str, np.ndarray], k: int, how: str) -> None:
    want = objects["mesh_sha256"][k]
    want = want.decode() if isinstance(want, bytes) else str(want)
    if e.sha256 != want:
        raise ConfigError(f"{e.name}: the catalogue's mesh differs from the one the dataset "
                          f"was made with; {how}")
    for field in ("mass", "friction"):
        given, made = np.float32(getattr(e, field)), np.float32(objects[field][k])
        if given != made:
            raise ConfigError(f"{e.name}: the catalogue gives {field} {float(given):g} where the "
                              f"dataset was made with {float(made):g}; {how}")


def _check_ranges(e: ObjectEntry, how: str) -> None:
    numbers = [e.mass, e.friction, e.rolling_friction, e.spinning_friction, e.volume,
               e.density, e.shell, *e.center_mass, *e.extents]
    if not all(isinstance(x, (int, float)) and math.isfinite(x) for x in numbers):
        raise ConfigError(f"{e.name}: the catalogue's physics numbers must be finite; {how}")
    if not (e.mass > 0 and min(e.extents) > 0 and e.friction >= 0
            and e.rolling_friction >= 0 and e.spinning_friction >= 0 and e.shell >= 0):
        raise ConfigError(f"{e.name}: the catalogue's mass and extents must be > 0, its "
                          f"frictions and shell >= 0; {how}")


def _check_files(catalogue: Catalogue, e: ObjectEntry, how: str) -> None:
    for path, want in ((catalogue.mesh_path(e.name), e.sha256),
                       (catalogue.collision_path(e.name), e.collision_sha256)):
        if not path.is_file() or _sha(path) != want:
            raise ConfigError(f"{path}: missing or not the file the catalogue's manifest "
                              f"records; {how}")
    if not _finite_obj(catalogue.collision_path(e.name).read_bytes()):
        raise ConfigError(f"{catalogue.collision_path(e.name)}: a vertex is not a finite "
                          f"number; {how}")


def _finite_obj(data: bytes) -> bool:
    """Whether every ``v`` line of an OBJ file holds finite numbers."""
    try:
        coords = [float(x) for line in data.splitlines() if line.startswith(b"v ")
                  for x in line.split()[1:4]]
    except ValueError:
        return False
    return all(math.isfinite(x) for x in coords)


def _plain(value: Any) -> Any:
    return list(value) if isinstance(value, (tuple, list)) else value


def _sha(path: Any) -> str:
    from grasp_bench.files import file_sha256

    return file_sha256(path)


def dataset_physics(path: Any, arrays: Mapping[str, Mapping[str, np.ndarray]],
                    attrs: Mapping[str, Any]) -> Mapping[str, str | None]:
    """``physics_inputs`` of a dataset file against the catalogue it carries, for ``info``
    and ``release``: a file whose carried catalogue was edited is refused. A file that carries
    none (made before files were carried) is checked against the catalogue it records where
    that one matches, else gets None: not checked."""
    from pathlib import Path

    from grasp_bench.data.carried import catalogue_of
    from grasp_bench.data.h5io import read_files

    if read_files(Path(path)) is not None:
        return physics_inputs(catalogue_of(attrs, None, path), arrays["objects"])
    try:
        return physics_inputs(catalogue_of(attrs, None, path), arrays["objects"])
    except ConfigError:
        return {"catalogue_manifest_sha256": None, "physics_sha256": None}
