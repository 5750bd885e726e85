"""Importing a lab's own meshes into a catalogue: the import manifest (class, scale, density
or mass, resting pose), each mesh repaired (objects/repair.py), rested and decomposed, in
parallel, into a new catalogue folder or added to an existing one."""

from __future__ import annotations

from collections.abc import Sequence
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from pathlib import Path

from grasp_bench.classes import class_id
from grasp_bench.config import from_dict, load_toml
from grasp_bench.errors import BadMeshError, ConfigError
from grasp_bench.logs import progress
from grasp_bench.objects.catalogue import (
    DEFAULT_CATALOGUE,
    NAME_PATTERN,
    BuiltObject,
    Catalogue,
    CatalogueConfig,
    check_name,
    finish_object,
    load_recipe,
    write_catalogue,
    write_manifest,
    write_objects,
)

#: A resting pose that turns the file's up axis by more than this (degrees) is reported.
UP_AXIS_CHANGED = 10.0

#: The up axes a file may have, each the direction that is turned onto +z.
UP_AXES = {"z": (0, 0, 1), "y": (0, 1, 0), "x": (1, 0, 0), "-z": (0, 0, -1),
           "-y": (0, -1, 0), "-x": (-1, 0, 0)}


@dataclass(frozen=True)
class ImportSpec:
    """One row of an import manifest: which file, which class, and optional overrides."""

    file: str
    class_name: str
    name: str = ""
    scale: float = 1.0
    density: float = 0.0
    #: kg: the object's real mass (its density follows from the repaired volume); 0: from
    #: the density.
    mass: float = 0.0
    #: "as-is" (the file's up axis kept), "stable" (the most probable resting pose), or ""
    #: for the manifest's default (``pose = ...`` at its top; "as-is" when not given).
    pose: str = ""
    #: The file's up axis ("z", "y", "x", "-z", "-y" or "-x"; "" for the manifest's default,
    #: ``up = ...`` at its top, else "z"): turned onto z before anything else, so that a
    #: y-up OBJ stands as it does in its file. ``pose`` then keeps or changes it.
    up: str = ""
    #: m: wall thickness of a container scanned as one closed surface (a bottle, a cup), so
    #: that its mass sits in its walls and its inertia is a hollow one's; 0: a solid.
    shell: float = 0.0


@dataclass(frozen=True)
class ImportReport:
    """What an import did: the catalogue of the good meshes, one line per refused file."""

    catalogue: Catalogue
    failures: tuple[tuple[str, str], ...]
    #: (file, the repair steps taken, how far the surface moved in metres) per repaired mesh.
    repairs: tuple[tuple[str, tuple[str, ...], float], ...] = ()
    #: (file, degrees) for each mesh whose resting pose turned its file's up axis.
    turned: tuple[tuple[str, float], ...] = ()
    #: The names of the objects this import added.
    imported: tuple[str, ...] = ()
    #: The file each of them came from, in the same order.
    files: tuple[str, ...] = ()


def read_import_manifest(path: str | Path) -> list[ImportSpec]:
    """Read an import manifest (TOML): ``[[objects]]`` rows with ``file`` and ``class``, and
    optional ``name``, ``scale`` (e.g. 0.001 for millimetres), ``density`` (kg/m^3) or
    ``mass`` (kg), ``shell`` (m, a hollow object's wall), ``up`` (the file's up axis) and
    ``pose``; a top-level ``pose`` and ``up`` are the defaults of the rows."""
    import dataclasses

    from grasp_bench.objects.meshes import POSES

    path = Path(path)
    data = load_toml(path)
    rows = data.get("objects")
    if not isinstance(rows, list) or not rows:
        raise ConfigError(f"{path}: expected one or more [[objects]] tables with file and class")
    unknown = sorted(set(data) - {"objects", "pose", "up"})
    if unknown:
        raise ConfigError(f"{path}: unknown top-level key(s) {', '.join(unknown)}; valid: "
                          "objects, pose, up")
    default_pose = data.get("pose", "as-is")
    if default_pose not in POSES:
        raise ConfigError(f"{path}: pose {default_pose!r} is not one of {', '.join(POSES)}")
    default_up = data.get("up", "z")
    if default_up not in UP_AXES:
        raise ConfigError(f"{path}: up {default_up!r} is not one of {', '.join(UP_AXES)}")
    specs = []
    for i, row in enumerate(rows):
        if not isinstance(row, dict):
            raise ConfigError(f"{path}: objects[{i}] is not a table")
        row = dict(row)
        if "class" in row:
            row["class_name"] = row.pop("class")
        if "file" not in row or "class_name" not in row:
            raise ConfigError(f"{path}: objects[{i}] needs both 'file' and 'class'")
        spec = from_dict(ImportSpec, row, f"{path}: objects[{i}]")
        class_id(spec.class_name)
        if spec.name:
            check_name(spec.name, f"{path}: objects[{i}]")
        if not spec.scale > 0 or spec.density < 0 or spec.mass < 0 or not 0 <= spec.shell < 1:
            raise ConfigError(f"{path}: objects[{i}] needs scale > 0, density >= 0, mass >= 0 "
                              "(0 = from the class density) and 0 <= shell < 1 m, found "
                              f"{spec.scale}, {spec.density}, {spec.mass}, {spec.shell}")
        if spec.density and spec.mass:
            raise ConfigError(f"{path}: objects[{i}] gives both density and mass; give one")
        pose = spec.pose or default_pose
        if pose not in POSES:
            raise ConfigError(f"{path}: objects[{i}] pose {pose!r} is not one of "
                              f"{', '.join(POSES)}")
        up = spec.up or default_up
        if up not in UP_AXES:
            raise ConfigError(f"{path}: objects[{i}] up {up!r} is not one of "
                              f"{', '.join(UP_AXES)}")
        specs.append(dataclasses.replace(spec, pose=pose, up=up))
    return specs


def _import_one(job: tuple[str, ImportSpec, str, float, CatalogueConfig]
                ) -> tuple[BuiltObject | None, str, tuple[str, ...], float, float]:
    """One mesh of an import: loaded, scaled, repaired, validated, rested, finished. Returns
    (the built object or None, why it was refused, the repair steps, how far they moved the
    surface (m), how far its resting pose tilts the file's up axis (degrees))."""
    from grasp_bench.objects import meshes
    from grasp_bench.objects.mass import mass_properties
    from grasp_bench.objects.repair import repair as repair_mesh

    path, spec, name, scale, cfg = job
    try:
        mesh = meshes.load_mesh_file(path)
        mesh.apply_scale(scale * spec.scale)  # first: the remesh tolerance is in metres
        if spec.up not in ("", "z"):
            import trimesh

            mesh.apply_transform(trimesh.geometry.align_vectors(UP_AXES[spec.up], (0, 0, 1)))
        fixed = repair_mesh(mesh)
        mesh = fixed.mesh
        try:
            meshes.validate(mesh)
        except BadMeshError as exc:
            raise BadMeshError(f"{fixed.found.describe()}: {exc}") from None
        rest = meshes.rest_pose(mesh, spec.pose)
        mesh.apply_transform(rest)
        volume = mass_properties(mesh, spec.shell)[0]  # the walls' volume when hollow
        density = (spec.mass / volume if spec.mass
                   else spec.density or cfg.densities.get(spec.class_name) or 500.0)
        b = finish_object(mesh, name=name, class_name=spec.class_name, set_name="imported",
                          template="imported", parameters={"scale": scale * spec.scale},
                          seed=0, density=float(density), cfg=cfg,
                          source=f"file:{spec.file}", licence="as the source file",
                          shell=spec.shell)
    except BadMeshError as exc:
        return None, str(exc), (), 0.0, 0.0
    return b, "", fixed.steps, fixed.hausdorff, meshes.up_axis_change(rest)


def import_meshes(folder: str | Path, out: str | Path, *, manifest: str | Path | None = None,
                  scale: float = 1.0, cfg: CatalogueConfig | None = None,
                  into: bool = False, workers: int = 1) -> ImportReport:
    """Import a folder of a lab's own meshes (OBJ/STL/PLY/GLB) as a catalogue in ``out``.

    Each mesh is scaled (``scale`` times the row's own), repaired (objects/repair.py: split
    non-manifold edges and vertices, drop degenerate and duplicate faces and loose debris,
    fix the winding, fill holes, or remesh within a tolerance), turned to its most probable
    resting pose, and re-centred. A mesh that cannot be made usable is reported as
    ``(file, reason)`` and skipped; the others still import.
    """
    folder = Path(folder)
    if not folder.is_dir():
        raise ConfigError(f"{folder}: not a folder of meshes")
    manifest = Path(manifest) if manifest is not None else folder / "manifest.toml"
    if not manifest.exists():
        raise ConfigError(
            f"{manifest}: missing import manifest; write one with an [[objects]] table per "
            "mesh giving file = \"...\" and class = \"...\" (see README)"
        )
    out = Path(out)
    base: Catalogue | None = None
    if into:
        base = Catalogue.load(out)  # a clear error when there is no catalogue there
    elif (out / "manifest.json").exists():
        raise ConfigError(
            f"{out}: already holds a catalogue (manifest.json); import into a new folder, "
            "or add to it with --into"
        )
    if not scale > 0:
        raise ConfigError(f"scale must be positive, found {scale}")
    specs = read_import_manifest(manifest)
    inside = folder.resolve()
    for spec in specs:  # a row may name only a file of the folder (links resolved)
        if Path(spec.file).is_absolute() or not (inside / spec.file).resolve().is_relative_to(
                inside):
            raise ConfigError(f"{manifest}: file {spec.file!r} lies outside {folder}; a row "
                              "names a mesh inside the folder it imports (copy it there)")
    if cfg is None:
        # Densities and friction of the published recipe, so imports weigh like its objects.
        recipe = DEFAULT_CATALOGUE / "recipe.toml"
        cfg = load_recipe(recipe) if recipe.exists() else CatalogueConfig()
    built: list[BuiltObject] = []
    files: list[str] = []
    failures: list[tuple[str, str]] = []
    repairs: list[tuple[str, tuple[str, ...], float]] = []
    turned: list[tuple[str, float]] = []
    names: set[str] = set()
    taken = {e.name for e in base.entries} if base is not None else set()
    jobs = []
    for spec in specs:  # names are checked here, the meshes in the workers
        name = spec.name or Path(spec.file).stem
        if not NAME_PATTERN.match(name):
            failures.append((spec.file, f"file name gives object name {name!r}, which is not "
                                        "allowed; set name = \"...\" in the manifest"))
        elif name in names:
            failures.append((spec.file, f"duplicate object name {name!r}"))
        elif name in taken:
            failures.append((spec.file, f"{out} already holds an object called {name!r}; set "
                                        "name = \"...\" in the manifest"))
        else:
            names.add(name)
            jobs.append((str(folder / spec.file), spec, name, scale, cfg))
    if workers > 1 and len(jobs) > 1:
        with ProcessPoolExecutor(min(workers, len(jobs))) as pool:
            done = list(progress(pool.map(_import_one, jobs), total=len(jobs),
                                 desc="importing meshes", unit="mesh"))
    else:
        done = [_import_one(j) for j in progress(jobs, desc="importing meshes", unit="mesh")]
    for (_, spec, _, _, _), (b, why, steps, moved, tilt) in zip(jobs, done, strict=True):
        if b is None:
            failures.append((spec.file, why))  # said once, by the caller
            continue
        built.append(b)
        files.append(spec.file)
        if steps:
            repairs.append((spec.file, steps, moved))
        if tilt > UP_AXIS_CHANGED:
            turned.append((spec.file, round(tilt, 1)))
    if not built:
        return ImportReport(Catalogue(out, [], {}), tuple(failures), tuple(repairs),
                            tuple(turned))
    if base is not None:
        cat = _extend_catalogue(base, built, str(folder))
    else:
        cat = write_catalogue(out, built, None, None,
                              extra_meta={"name": f"imported:{folder.name}",
                                          "imported_from": str(folder)})
    return ImportReport(cat, tuple(failures), tuple(repairs), tuple(turned),
                        tuple(b.entry.name for b in built), tuple(files))


def _extend_catalogue(base: Catalogue, built: Sequence[BuiltObject], source: str) -> Catalogue:
    """Add imported objects to the catalogue ``base``: their files written, then its
    manifest rewritten with the old rows and the new (the objects' sha256 with them), the
    import recorded in ``imports``. Objects already there are left as they are."""
    write_objects(base.root, built)
    meta = dict(base.meta)
    meta["imports"] = [*meta.get("imports", []),
                       {"from": source, "objects": [b.entry.name for b in built]}]
    entries = [*base.entries, *(b.entry for b in built)]
    write_manifest(base.root, meta, entries)
    return Catalogue(base.root, entries, meta)
