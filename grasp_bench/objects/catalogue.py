"""The object catalogue: built from a recipe (templates, counts, a master seed), committed with
a manifest of sha256 values, loaded by every later stage, and extended by importing a lab's
own meshes.

A catalogue folder holds ``manifest.json``, ``meshes/NAME.ply`` (the true shape, object frame)
and ``collision/NAME.obj`` (its convex decomposition for pybullet). ``object_meshes/`` at the
repository root is the published catalogue; ``object_meshes/recipe.toml`` rebuilds it.
"""

from __future__ import annotations

import difflib
import hashlib
import json
import os
import re
from collections.abc import Iterable, Mapping, Sequence
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from grasp_bench import __version__
from grasp_bench.classes import CLASSES, class_id
from grasp_bench.config import config_hash, from_dict, load_json, load_toml, to_dict
from grasp_bench.errors import BadMeshError, ConfigError, GraspBenchError
from grasp_bench.logs import get_logger, progress
from grasp_bench.resources import resource_dir
from grasp_bench.seeds import seed_for

if TYPE_CHECKING:
    import trimesh

log = get_logger(__name__)

MANIFEST_FORMAT = "grasp_bench-catalogue"
MANIFEST_VERSION = 1

#: The committed catalogue: next to the package in a source checkout, inside it in a wheel.
DEFAULT_CATALOGUE = resource_dir("object_meshes")

SETS = ("catalogue", "novel", "imported")

#: What an object name may be: it names files, so no separators and no leading dot.
NAME_PATTERN = re.compile(r"^[A-Za-z0-9_][A-Za-z0-9_.-]{0,99}$")


def check_name(name: str, where: str) -> str:
    """Return ``name`` if it is a valid object name, else raise ConfigError."""
    if not isinstance(name, str) or not NAME_PATTERN.match(name):
        raise ConfigError(
            f"{where}: object name {name!r} is not allowed; use letters, digits, '_', '-' "
            "and '.', starting with a letter, digit or '_'"
        )
    return name


def default_catalogue_dir() -> Path:
    """The catalogue used when none is named: ``$GRASP_BENCH_CATALOGUE`` or ``object_meshes/``."""
    env = os.environ.get("GRASP_BENCH_CATALOGUE")
    return Path(env) if env else DEFAULT_CATALOGUE


@dataclass(frozen=True)
class TemplateCount:
    """How many objects of one template the recipe makes."""

    template: str
    count: int = 1


@dataclass(frozen=True)
class CatalogueConfig:
    """The recipe of a catalogue (``object_meshes/recipe.toml``)."""

    name: str = "grasp_bench-catalogue"
    version: str = "1.0.0"
    master_seed: int = 0
    #: Bulk density (kg/m^3) per class: the mass of a solid model of a hollow real object, so
    #: cans and boxes get the weight of a full can or a packed box, not of solid metal.
    densities: Mapping[str, float] = field(default_factory=dict)
    #: Per-template density overrides (kg/m^3).
    template_densities: Mapping[str, float] = field(default_factory=dict)
    #: Coulomb friction coefficient of every object (DESIGN: at most 0.6 unless measured).
    friction: float = 0.5
    #: pybullet rolling and spinning friction (metres: resisting torque per newton of normal
    #: force), the rolling resistance a table gives real objects (recipe.toml says what was
    #: measured to choose them).
    rolling_friction: float = 0.002
    spinning_friction: float = 0.002
    #: Convex decomposition (meshes.convex_pieces): the volume a hull may add to its part, as a
    #: fraction and in cubic metres, and the most pieces per object.
    collision_rel_tolerance: float = 0.2
    collision_abs_tolerance: float = 2e-7
    collision_max_pieces: int = 96
    licence: str = "CC0-1.0"
    objects: tuple[TemplateCount, ...] = ()


@dataclass(frozen=True)
class ObjectEntry:
    """One object of a catalogue, as its manifest row."""

    name: str
    class_name: str
    set: str
    template: str
    parameters: Mapping[str, float]
    seed: int
    sha256: str
    collision_sha256: str
    n_collision_pieces: int
    collision_excess: float
    volume: float
    mass: float
    density: float
    friction: float
    rolling_friction: float
    spinning_friction: float
    extents: tuple[float, float, float]
    center_mass: tuple[float, float, float]
    licence: str
    source: str
    #: Wall thickness (m) of a hollow object (objects.mass.mass_properties); 0: a solid. Written
    #: to the manifest only when set.
    shell: float = 0.0

    @property
    def class_id(self) -> int:
        """Id of the object's class (index into ``CLASSES``)."""
        return class_id(self.class_name)

    def to_json(self) -> dict[str, Any]:
        d = {k: getattr(self, k) for k in self.__dataclass_fields__}
        d["parameters"] = dict(self.parameters)
        d["extents"] = list(self.extents)
        d["center_mass"] = list(self.center_mass)
        if not self.shell:
            del d["shell"]
        return d


class Catalogue:
    """A catalogue folder: its manifest entries, and their meshes loaded on demand."""

    def __init__(self, root: str | Path, entries: Sequence[ObjectEntry], meta: Mapping[str, Any]):
        self.root = Path(root)
        self.entries = tuple(entries)
        self.meta = dict(meta)
        self._by_name = {e.name: e for e in self.entries}
        #: Loaded meshes by name, with the file's (mtime, size) they were read at.
        self._meshes: dict[str, tuple[tuple[int, int], trimesh.Trimesh]] = {}

    @classmethod
    def load(cls, root: str | Path | None = None) -> Catalogue:
        """Read ``root/manifest.json`` (default: the committed catalogue)."""
        root = Path(root) if root is not None else default_catalogue_dir()
        path = root / "manifest.json"
        if not path.exists():
            raise ConfigError(
                f"{root}: no catalogue here (missing manifest.json); build one with "
                "'grasp-bench objects build --out-dir DIR' or pass --catalogue DIR"
            )
        data = load_json(path, "catalogue manifest")
        if not isinstance(data.get("objects", []), list):
            raise ConfigError(f"{path}: expected a JSON object with an 'objects' list")
        if data.get("format") != MANIFEST_FORMAT:
            raise ConfigError(
                f"{path}: format is {data.get('format')!r}, expected {MANIFEST_FORMAT!r}"
            )
        entries = [_entry_from_json(row, path) for row in data.get("objects", [])]
        meta = {k: v for k, v in data.items() if k != "objects"}
        return cls(root, entries, meta)

    def __len__(self) -> int:
        return len(self.entries)

    def __iter__(self):
        return iter(self.entries)

    def entry(self, name: str) -> ObjectEntry:
        """The entry called ``name``; an unknown name suggests the closest ones."""
        try:
            return self._by_name[name]
        except KeyError:
            close = difflib.get_close_matches(name, self._by_name, n=5, cutoff=0.5)
            hint = f"; did you mean: {', '.join(close)}" if close else ""
            raise ConfigError(
                f"no object {name!r} in catalogue {self.root}{hint} "
                "(see 'grasp-bench objects list')"
            ) from None

    def select(self, sets: Iterable[str] = SETS) -> list[ObjectEntry]:
        """The entries whose set is one of ``sets`` (catalogue, novel, imported)."""
        wanted = set(sets)
        return [e for e in self.entries if e.set in wanted]

    def mesh_path(self, name: str) -> Path:
        return self.root / "meshes" / f"{self.entry(name).name}.ply"

    def collision_path(self, name: str) -> Path:
        return self.root / "collision" / f"{self.entry(name).name}.obj"

    def mesh(self, name: str) -> trimesh.Trimesh:
        """The true mesh of object ``name`` (object frame, metres): a copy of the one read
        once per catalogue (read again when the file changes), as a capture asks for it
        three times and reading it cost 4 ms against 1 ms for a copy."""
        return self._held(name).copy()

    def hull_vertices(self, name: str) -> np.ndarray:
        """The vertices (n, 3) of the convex hull of ``name``'s true mesh (object frame),
        computed once per mesh read."""
        return np.array(self._held(name).convex_hull.vertices, dtype=np.float64)

    def _held(self, name: str) -> trimesh.Trimesh:
        """The mesh read once (never handed out: callers get copies)."""
        path = self.mesh_path(name)
        try:
            st = path.stat()
        except OSError:
            raise ConfigError(f"{path}: mesh file missing from the catalogue") from None
        stamp = (st.st_mtime_ns, st.st_size)
        held = self._meshes.get(name)
        if held is None or held[0] != stamp:
            held = self._meshes[name] = (stamp, self._read_mesh(path))
        return held[1]

    def __getstate__(self) -> dict[str, Any]:
        return {**self.__dict__, "_meshes": {}}  # a pickled catalogue reads its meshes anew

    def _read_mesh(self, path: Path) -> trimesh.Trimesh:
        import trimesh

        try:
            mesh = trimesh.load(str(path), force="mesh", process=False)
        except Exception as exc:  # trimesh raises many types for corrupt files
            raise BadMeshError(f"{path}: cannot be read ({type(exc).__name__}: {exc}); "
                               "rebuild or re-import the catalogue") from None
        if not isinstance(mesh, trimesh.Trimesh) or len(mesh.faces) == 0:
            raise BadMeshError(f"{path}: holds no triangles; rebuild or re-import it")
        return mesh

    def posed_mesh(self, name: str, pose: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The true mesh of ``name`` moved to ``pose`` (4, 4): (vertices (n, 3) float64 world
        frame, faces (m, 3))."""
        mesh = self._held(name)
        v = np.asarray(mesh.vertices, dtype=np.float64) @ pose[:3, :3].T + pose[:3, 3]
        return v, np.array(mesh.faces)

    def verify(self) -> list[str]:
        """Check every file against its manifest sha256; return one line per mismatch."""
        problems = []
        from grasp_bench.files import file_sha256

        for e in self.entries:
            for path, want in ((self.mesh_path(e.name), e.sha256),
                               (self.collision_path(e.name), e.collision_sha256)):
                if not path.exists():
                    problems.append(f"{path}: missing")
                elif file_sha256(path) != want:
                    problems.append(f"{path}: sha256 differs from the manifest")
        return problems


def _entry_from_json(row: Mapping[str, Any], where: Path) -> ObjectEntry:
    if not isinstance(row, Mapping):
        raise ConfigError(f"{where}: an object row is not a JSON object")
    check_name(row.get("name", ""), str(where))
    try:
        row = dict(row)
        row["extents"] = tuple(row["extents"])
        row["center_mass"] = tuple(row["center_mass"])
        return ObjectEntry(**row)
    except (TypeError, KeyError) as exc:
        name = row.get("name", "?")
        raise ConfigError(f"{where}: malformed object row {name!r} ({exc})") from None


# --------------------------------------------------------------------------- building


def load_recipe(path: str | Path) -> CatalogueConfig:
    """Load and check a catalogue recipe TOML."""
    cfg = from_dict(CatalogueConfig, load_toml(path), str(path))
    from grasp_bench.objects.shapes import TEMPLATES

    for tc in cfg.objects:
        if tc.template not in TEMPLATES:
            raise ConfigError(
                f"{path}: unknown template {tc.template!r}; valid templates are: "
                f"{', '.join(TEMPLATES)}"
            )
        if tc.count < 1:
            raise ConfigError(f"{path}: template {tc.template!r} has count {tc.count}, need >= 1")
    for name in cfg.densities:
        class_id(name)
    return cfg


def object_seed(master_seed: int, name: str) -> np.random.SeedSequence:
    """The seed sequence of one object, keyed by its name only (never by build order)."""
    return seed_for(master_seed, name)


def sample_parameters(ranges: Mapping[str, tuple[float, float]], rng: np.random.Generator
                      ) -> dict[str, float]:
    """Draw each parameter uniformly in its range, rounded to 0.1 mm (or 1e-4 rad)."""
    out = {}
    for key in sorted(ranges):
        lo, hi = ranges[key]
        out[key] = float(lo) if lo == hi else round(float(rng.uniform(lo, hi)), 4)
    return out


@dataclass(frozen=True)
class BuildJob:
    """One object a recipe makes: its name, template, set, seed and sampled parameters."""

    name: str
    template: str
    set: str
    seed_entropy: int
    parameters: Mapping[str, float]
    density: float
    cfg: CatalogueConfig


def plan(cfg: CatalogueConfig) -> list[BuildJob]:
    """The objects a recipe makes, in manifest order, with their sampled parameters."""
    from grasp_bench.objects.shapes import TEMPLATES

    jobs = []
    for tc in cfg.objects:
        t = TEMPLATES[tc.template]
        for i in range(tc.count):
            name = t.name if (t.novel and tc.count == 1) else f"{t.name}_{i + 1:02d}"
            ss = object_seed(cfg.master_seed, name)
            params = sample_parameters(t.ranges, np.random.default_rng(ss))
            density = cfg.template_densities.get(t.name, cfg.densities.get(t.class_name))
            if density is None:
                raise ConfigError(f"recipe has no density for class {t.class_name!r}")
            jobs.append(BuildJob(name, t.name, "novel" if t.novel else "catalogue",
                             int(ss.spawn_key[0]), params, float(density), cfg))
    names = [j.name for j in jobs]
    dupes = sorted({n for n in names if names.count(n) > 1})
    if dupes:
        raise ConfigError(f"recipe makes duplicate object names: {', '.join(dupes)}")
    return jobs


@dataclass(frozen=True)
class BuiltObject:
    """A finished object: its manifest row and the bytes of its two files (the true mesh as
    binary PLY, the convex decomposition as OBJ text), not yet written."""

    entry: ObjectEntry
    mesh_bytes: bytes
    collision_text: str


def finish_object(mesh: trimesh.Trimesh, *, name: str, class_name: str, set_name: str,
                  template: str, parameters: Mapping[str, float], seed: int, density: float,
                  cfg: CatalogueConfig, source: str, licence: str, shell: float = 0.0
                  ) -> BuiltObject:
    """Canonicalise a resting mesh, decompose it, and make its manifest row and file bytes;
    ``shell`` > 0 (m) makes it hollow, with walls that thick, for its mass properties."""
    from grasp_bench.objects import meshes
    from grasp_bench.objects.mass import mass_properties

    mesh = meshes.canonicalise(mesh)
    meshes.validate(mesh)
    solid = meshes.trimesh_to_manifold(mesh)
    pieces = meshes.convex_pieces(solid, cfg.collision_rel_tolerance,
                                  cfg.collision_abs_tolerance, cfg.collision_max_pieces)
    data = meshes.mesh_bytes(mesh)
    text = meshes.collision_obj_text(pieces)
    # Mass properties from the float32 vertices actually written, so a reader recomputes them.
    written = _reload_ply(data)
    volume, center_mass, _ = mass_properties(written, shell)
    entry = ObjectEntry(
        name=name,
        class_name=class_name,
        set=set_name,
        template=template,
        parameters=dict(parameters),
        seed=seed,
        sha256=hashlib.sha256(data).hexdigest(),
        collision_sha256=hashlib.sha256(text.encode()).hexdigest(),
        n_collision_pieces=len(pieces.pieces),
        collision_excess=round(pieces.excess_ratio, 4),
        volume=volume,
        mass=round(volume * density, 6),
        density=density,
        friction=cfg.friction,
        rolling_friction=cfg.rolling_friction,
        spinning_friction=cfg.spinning_friction,
        extents=tuple(float(x) for x in written.extents),  # type: ignore[arg-type]
        center_mass=tuple(float(x) for x in center_mass),  # type: ignore[arg-type]
        licence=licence,
        source=source,
        shell=shell,
    )
    return BuiltObject(entry, data, text)


def _reload_ply(data: bytes) -> trimesh.Trimesh:
    import io

    import trimesh

    return trimesh.load(io.BytesIO(data), file_type="ply", force="mesh", process=False)


def _build_one(job: BuildJob) -> BuiltObject:
    from grasp_bench.objects import meshes, shapes

    t = shapes.TEMPLATES[job.template]
    mesh = meshes.manifold_to_trimesh(shapes.build(job.template, job.parameters))
    return finish_object(mesh, name=job.name, class_name=t.class_name, set_name=job.set,
                         template=job.template, parameters=job.parameters,
                         seed=job.seed_entropy, density=job.density, cfg=job.cfg,
                         source=f"template:{job.template}", licence=job.cfg.licence)


def build_catalogue(cfg: CatalogueConfig, out: str | Path, *, workers: int = 1,
                    recipe_text: str | None = None) -> Catalogue:
    """Build every object of ``cfg`` into the folder ``out`` and write its manifest.

    Files are written through ``.part`` names and renamed; the manifest last, so an
    interrupted build leaves no manifest that points at missing files. The result is the same
    for any number of ``workers``.
    """
    out = Path(out)
    jobs = plan(cfg)
    built: list[BuiltObject] = []
    if workers > 1:
        with ProcessPoolExecutor(workers) as pool:
            built = list(progress(pool.map(_build_one, jobs), total=len(jobs),
                                  desc="building catalogue", unit="obj"))
    else:
        built = [_build_one(j) for j in progress(jobs, desc="building catalogue", unit="obj")]
    return write_catalogue(out, [b for b in built], cfg, recipe_text)


def write_objects(root: Path, built: Sequence[BuiltObject]) -> None:
    """Each built object's mesh and collision files into the catalogue folder ``root``."""
    from grasp_bench.files import write_atomic

    for b in built:
        write_atomic(root / "meshes" / f"{b.entry.name}.ply", b.mesh_bytes)
        write_atomic(root / "collision" / f"{b.entry.name}.obj", b.collision_text)


def write_manifest(root: Path, meta: Mapping[str, Any], entries: Sequence[ObjectEntry]) -> None:
    """``root/manifest.json``: the catalogue's metadata and one row per object."""
    from grasp_bench.files import write_atomic

    doc = dict(meta, objects=[e.to_json() for e in entries])
    write_atomic(root / "manifest.json", json.dumps(doc, indent=1) + "\n")


def write_catalogue(out: Path, built: Sequence[BuiltObject], cfg: CatalogueConfig | None,
                    recipe_text: str | None, extra_meta: Mapping[str, Any] | None = None
                    ) -> Catalogue:
    """Write a new catalogue folder ``out``: every object's files, then ``manifest.json``
    (with the recipe ``cfg`` and its hash when given, and ``extra_meta``), then
    ``recipe.toml`` when ``recipe_text`` is given; files of objects no longer built are
    removed."""
    from grasp_bench.files import write_atomic

    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise GraspBenchError(
            f"{out}: cannot create the catalogue folder ({exc.strerror})"
        ) from None
    write_objects(out, built)
    meta: dict[str, Any] = {
        "format": MANIFEST_FORMAT,
        "format_version": MANIFEST_VERSION,
        "grasp_bench_version": __version__,
        "classes": list(CLASSES),
        "frame": "object frame: metres, z up, resting on z = 0, centre of mass at x = y = 0",
        "mesh_format": "binary PLY, float32 vertices snapped to a 1e-6 m grid",
        "collision_format": "Wavefront OBJ, one convex hull per 'o' group",
    }
    if cfg is not None:
        meta.update(name=cfg.name, version=cfg.version, master_seed=cfg.master_seed,
                    recipe=to_dict(cfg), recipe_hash=config_hash(cfg))
    if extra_meta:
        meta.update(extra_meta)
    entries = [b.entry for b in built]
    write_manifest(out, meta, entries)
    if recipe_text is not None:
        write_atomic(out / "recipe.toml", recipe_text)
    # Files of objects an earlier build made and this one does not are stale: remove them
    # (after the new manifest is in place), so the folder holds what its manifest lists.
    keep = {b.entry.name for b in built}
    for sub, ext in (("meshes", ".ply"), ("collision", ".obj")):
        for path in sorted((out / sub).glob(f"*{ext}")):
            if path.stem not in keep:
                path.unlink()
    return Catalogue(out, entries, meta)


def compare_manifests(built: Catalogue, reference: Catalogue) -> list[str]:
    """One line per object whose sha256 (mesh or collision) differs, or that is missing."""
    lines = []
    ref = {e.name: e for e in reference.entries}
    for e in built.entries:
        r = ref.pop(e.name, None)
        if r is None:
            lines.append(f"{e.name}: not in the reference catalogue")
        elif r.sha256 != e.sha256:
            lines.append(f"{e.name}: mesh sha256 {e.sha256[:12]} != reference {r.sha256[:12]}")
        elif r.collision_sha256 != e.collision_sha256:
            lines.append(f"{e.name}: collision sha256 differs from the reference")
    lines.extend(f"{name}: in the reference but not rebuilt" for name in ref)
    return lines
