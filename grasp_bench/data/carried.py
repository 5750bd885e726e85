"""The catalogue behind a dataset file: recorded in its root attributes
(``catalogue_record``), carried in the file (``embedded_files``, h5io's FILES_GROUP) and
found again by score and verify (``catalogue_of``), so that they need only the file."""

from __future__ import annotations

import hashlib
import os
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

from grasp_bench.errors import ConfigError
from grasp_bench.objects.catalogue import Catalogue


def catalogue_record(catalogue: Catalogue | None) -> dict[str, str]:
    """The attributes that name a dataset's catalogue: ``catalogue`` ("committed" for the
    shipped object_meshes/, so that the file does not depend on where a checkout lies; else
    "folder:NAME", the folder's name alone, never a path of the machine that made it; "none"
    for real captures) and ``catalogue_manifest_sha256`` (of its manifest.json), by which
    score and verify know it again."""
    from grasp_bench.files import file_sha256
    from grasp_bench.objects.catalogue import default_catalogue_dir

    if catalogue is None:
        return {"catalogue": "none", "catalogue_manifest_sha256": ""}
    root = Path(catalogue.root).resolve()
    where = "committed" if root == default_catalogue_dir().resolve() else f"folder:{root.name}"
    return {"catalogue": where,
            "catalogue_manifest_sha256": file_sha256(root / "manifest.json")}


def embedded_files(catalogue: Catalogue, names: Iterable[str]) -> dict[str, bytes]:
    """What a dataset made from ``catalogue`` carries (h5io.FILES_GROUP) so that score and
    verify need only the file: the catalogue's manifest.json as it is (its sha256 is the
    dataset's ``catalogue_manifest_sha256``) and the mesh and collision files of the objects
    ``names``, each checked against the manifest first. The committed catalogue's 97 objects
    are 4.5 MB of files, 1.26 MB in the file once compressed (gzip level 6)."""
    from grasp_bench.files import file_sha256

    files = {"manifest.json": (catalogue.root / "manifest.json").read_bytes()}
    for name in sorted(set(names)):
        e = catalogue.entry(name)
        for path, want in ((catalogue.mesh_path(name), e.sha256),
                           (catalogue.collision_path(name), e.collision_sha256)):
            if not path.is_file() or file_sha256(path) != want:
                raise ConfigError(f"{path}: missing or not the file its manifest records; "
                                  "rebuild or re-import the catalogue")
            files[f"{path.parent.name}/{path.name}"] = path.read_bytes()
    return files


#: Catalogues unpacked from dataset files this process: (path, size, mtime) -> Catalogue.
_UNPACKED: dict[tuple[str, int, int], Catalogue] = {}


def _unpacked(dataset: Path, attrs: Mapping[str, Any]) -> Catalogue | None:
    """The catalogue a dataset file carries, unpacked into a temporary folder removed when
    the process ends (pybullet and the workers read files), after checking the manifest
    against the recorded sha256 and every file against the manifest; None when the file
    carries none."""
    import atexit
    import shutil
    import tempfile

    from grasp_bench.data.h5io import read_files

    st = dataset.stat()
    key = (str(dataset.resolve()), st.st_size, st.st_mtime_ns)
    if key in _UNPACKED:
        return _UNPACKED[key]
    files = read_files(dataset)
    if files is None:
        return None
    bad = f"{dataset}: the catalogue it carries"
    manifest = files.get("manifest.json")
    if manifest is None or hashlib.sha256(manifest).hexdigest() != str(
            attrs.get("catalogue_manifest_sha256", "")):
        raise ConfigError(f"{bad} has no manifest.json with the recorded sha256; the file was "
                          "changed after it was written: generate or download it again")
    root = Path(tempfile.mkdtemp(prefix="grasp_bench-catalogue-"))
    atexit.register(shutil.rmtree, root, True)
    (root / "manifest.json").write_bytes(manifest)
    cat = Catalogue.load(root)
    entries = {e.name: e for e in cat.entries}
    for name, data in files.items():
        if name == "manifest.json":
            continue
        sub, _, stem_ext = name.partition("/")
        stem, ext = os.path.splitext(stem_ext)
        kind = {("meshes", ".ply"): "sha256", ("collision", ".obj"): "collision_sha256"}.get(
            (sub, ext))
        entry = entries.get(stem)
        if kind is None or entry is None or hashlib.sha256(data).hexdigest() != getattr(
                entry, kind):
            raise ConfigError(f"{bad} holds {name!r}, which its manifest does not record; the "
                              "file was changed after it was written: generate or download "
                              "it again")
        (root / sub).mkdir(exist_ok=True)
        (root / sub / stem_ext).write_bytes(data)
    _UNPACKED[key] = cat
    return cat


def catalogue_of(attrs: Mapping[str, Any], given: str | Path | None = None,
                 dataset: str | Path | None = None) -> Catalogue:
    """The catalogue a dataset was made from: ``given`` (``--catalogue``) when there is one;
    else the one the ``dataset`` file carries (embedded_files); else the one its root
    attributes record (data/assemble.catalogue_record): the committed catalogue (also for
    files made before the record), or a folder whose manifest.json must still have the
    recorded sha256. Otherwise a ConfigError that names the catalogue."""
    from grasp_bench.files import file_sha256

    if given is not None:
        return Catalogue.load(given)
    if dataset is not None:
        carried = _unpacked(Path(dataset), attrs)
        if carried is not None:
            return carried
    where = str(attrs.get("catalogue", "committed"))
    if where in ("committed", "none"):
        return Catalogue.load(None)
    want = str(attrs.get("catalogue_manifest_sha256", ""))
    if where.startswith("folder:"):  # known by name only: the file carries it, or --catalogue
        raise ConfigError(f"the dataset was made from the catalogue folder {where[7:]!r} "
                          f"(manifest sha256 {want[:12]}), which the file does not carry; "
                          "pass --catalogue DIR")
    manifest = Path(where) / "manifest.json"  # files made before 2026-12-25 record a path
    if not manifest.is_file():
        raise ConfigError(f"the dataset was made from the catalogue {where} (manifest sha256 "
                          f"{want[:12]}), which is not on this machine; pass --catalogue DIR")
    if file_sha256(manifest) != want:
        raise ConfigError(f"{manifest} has changed since the dataset was made from it (sha256 "
                          f"{want[:12]} recorded); pass --catalogue with the catalogue it was "
                          "made from")
    return Catalogue.load(where)
