"""The registry of published dataset versions and checkpoints (``registry.toml``): for each
``name@version`` its files (name, size, sha256), the mirrors that host them, its licence and
its citation.

A registry is a TOML file with one table per version, ``[datasets."NAME@VERSION"]``, and one
per trained network, ``[checkpoints."NAME@VERSION"]`` (its model, the dataset it was trained
on and its sha256: what a leaderboard entry names). The one shipped with grasp_bench is
``grasp_bench/registry.toml``; a lab points at its own with ``--registry FILE`` (download,
cite). ``grasp-bench release`` prints the entry of a new version, ready to paste.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from grasp_bench.config import from_dict, load_toml, require
from grasp_bench.errors import ConfigError

#: The registry shipped inside the package.
DEFAULT_REGISTRY = Path(__file__).with_name("registry.toml")

REGISTRY_VERSION = 1

_NAME = re.compile(r"[A-Za-z0-9][A-Za-z0-9._-]*")
_SEMVER = re.compile(r"(0|[1-9]\d*)\.(0|[1-9]\d*)\.(0|[1-9]\d*)(?:-([0-9A-Za-z.-]+))?")
_SHA256 = re.compile(r"[0-9a-f]{64}")
_BIBTEX_KEY = re.compile(r"[A-Za-z0-9_:.+-]+")
_BIBTEX_TYPE = re.compile(r"[a-z]+")
#: Fields whose value is verbatim (LaTeX specials are not escaped there).
_VERBATIM = {"url", "doi", "eprint"}


def semver_key(version: str) -> tuple[Any, ...]:
    """A sort key for a semantic version: releases after their pre-releases, numeric
    pre-release identifiers before alphanumeric ones (semver.org §11)."""
    m = _SEMVER.fullmatch(version)
    if m is None:
        raise ConfigError(f"{version!r} is not a semantic version (MAJOR.MINOR.PATCH)")
    major, minor, patch, pre = m.groups()
    if pre is None:
        return (int(major), int(minor), int(patch), 1, ())
    ids = tuple((0, int(p), "") if p.isdigit() else (1, 0, p) for p in pre.split("."))
    return (int(major), int(minor), int(patch), 0, ids)


def is_semver(version: str) -> bool:
    """True when ``version`` is MAJOR.MINOR.PATCH with an optional -PRERELEASE."""
    return _SEMVER.fullmatch(version) is not None


def parse_spec(spec: str) -> tuple[str, str | None]:
    """``NAME`` or ``NAME@VERSION`` as (name, version or None)."""
    name, sep, version = spec.partition("@")
    if not _NAME.fullmatch(name) or (sep and not is_semver(version)):
        raise ConfigError(f"{spec!r} is not NAME or NAME@VERSION with a semantic version "
                          "(e.g. grasp_bench-small@0.6.0)")
    return name, (version if sep else None)


@dataclass(frozen=True)
class FileEntry:
    """One published file of a dataset version."""

    #: A plain file name (no folders): it is written as ``DIR/name``.
    name: str
    #: Bytes.
    size: int
    #: sha256 of its bytes, lower-case hex.
    sha256: str

    def __post_init__(self) -> None:
        require(_NAME.fullmatch(self.name) is not None and ".." not in self.name,
                f"file name {self.name!r} must be a plain file name (letters, digits, . _ -)")
        require(self.size >= 0, f"size of {self.name} must be >= 0")
        require(_SHA256.fullmatch(self.sha256) is not None,
                f"sha256 of {self.name} must be 64 lower-case hex digits")


@dataclass(frozen=True)
class Citation:
    """A BibTeX entry: its type (misc, mastersthesis, ...), key and fields in order.

    Values are plain text: braces protect capitalisation as usual, and the LaTeX specials
    ``_ & % # $`` are escaped when printed (except in url, doi and eprint).
    """

    type: str
    key: str
    fields: tuple[tuple[str, str], ...]

    def bibtex(self) -> str:
        """The entry as BibTeX text, ending in a newline."""
        width = max((len(k) for k, _ in self.fields), default=0)
        lines = [f"@{self.type}{{{self.key},"]
        for k, v in self.fields:
            lines.append(f"  {k:<{width}} = {{{v if k in _VERBATIM else _escape(v)}}},")
        return "\n".join(lines) + "\n}\n"


def _escape(text: str) -> str:
    return re.sub(r"(?<!\\)([_&%#$])", r"\\\1", text)


def citation_from_table(table: dict[str, Any], where: str) -> Citation:
    """A Citation from a TOML table: ``type``, ``key`` and the BibTeX fields as strings."""
    if not isinstance(table, dict):
        raise ConfigError(f"{where}: expected a table with type, key and BibTeX fields")
    missing = [k for k in ("type", "key") if k not in table]
    if missing:
        raise ConfigError(f"{where}: missing {', '.join(missing)} (the BibTeX entry type, e.g. "
                          "'misc', and its key)")
    kind, key = table["type"], table["key"]
    if not isinstance(kind, str) or not _BIBTEX_TYPE.fullmatch(kind):
        raise ConfigError(f"{where}.type: expected a BibTeX entry type such as 'misc', "
                          f"found {kind!r}")
    if not isinstance(key, str) or not _BIBTEX_KEY.fullmatch(key):
        raise ConfigError(f"{where}.key: expected a BibTeX key (letters, digits, _ : . + -), "
                          f"found {key!r}")
    fields = [(k, v) for k, v in table.items() if k not in ("type", "key")]
    if not fields:
        raise ConfigError(f"{where}: no BibTeX fields (give at least title)")
    for k, v in fields:
        if not isinstance(v, str) or not _BIBTEX_TYPE.fullmatch(k):
            raise ConfigError(f"{where}.{k}: expected a lower-case field name with a string "
                              f"value, found {v!r}")
        if not _balanced(v):
            raise ConfigError(f"{where}.{k}: unbalanced braces in {v!r}")
    return Citation(kind, key, tuple(fields))


def _balanced(text: str) -> bool:
    depth = 0
    for ch in re.sub(r"\\[{}]", "", text):
        depth += {"{": 1, "}": -1}.get(ch, 0)
        if depth < 0:
            return False
    return depth == 0


#: The GraspCaps thesis, as its front matter (shared/reference/graspcaps-thesis.txt) gives
#: it. That copy names neither the author nor the year, so neither is filled in here.
THESIS = Citation(
    type="mastersthesis",
    key="graspcaps_thesis",
    fields=(
        ("title", "Are capsule networks sufficient for grasping familiar objects?: An "
                  "approach and experiments with a dual-arm robot"),
        ("school", "University of Groningen"),
        ("type", "Master's thesis, MSc Artificial Intelligence"),
    ),
)

THESIS_NOTE = ("% The copy of the thesis grasp_bench works from names neither its author nor "
               "its year:\n% add author and year from the published thesis.\n")


@dataclass(frozen=True)
class _Table:
    """The keys of one ``[datasets."NAME@VERSION"]`` table."""

    description: str = ""
    licence: str = ""
    mirrors: tuple[str, ...] = ()
    files: tuple[FileEntry, ...] = ()
    citation: dict[str, Any] = field(default_factory=dict)
    #: Free text for the reader: why it is not hosted, what is special about it.
    note: str = ""
    #: The command that reproduces it bit for bit, shown when no mirror is published.
    regenerate: str = ""
    #: The dataset's content hash and config hash (root attributes of its .h5 file).
    content_hash: str = ""
    config_hash: str = ""


@dataclass(frozen=True)
class _CheckpointTable:
    """The keys of one ``[checkpoints."NAME@VERSION"]`` table."""

    model: str
    #: The dataset it was trained on (NAME@VERSION) and that file's content hash.
    trained_on: str
    dataset_content_hash: str
    #: sha256 of the checkpoint file: what a leaderboard entry's checkpoint_sha256 names.
    sha256: str
    description: str = ""
    licence: str = ""
    mirrors: tuple[str, ...] = ()
    files: tuple[FileEntry, ...] = ()
    citation: dict[str, Any] = field(default_factory=dict)
    note: str = ""
    #: The command that trains it again (bit for bit on the machine class it names).
    regenerate: str = ""


@dataclass(frozen=True)
class DatasetEntry:
    """One published dataset version, or (``kind`` "checkpoint") one trained network."""

    name: str
    version: str
    description: str
    licence: str
    #: Base URLs tried in turn; a file is fetched from ``MIRROR/FILE``. Empty: not hosted.
    mirrors: tuple[str, ...]
    files: tuple[FileEntry, ...]
    citation: Citation
    note: str = ""
    regenerate: str = ""
    content_hash: str = ""
    config_hash: str = ""
    kind: str = "dataset"
    #: A checkpoint's: its model, the dataset it was trained on, its file's sha256.
    model: str = ""
    trained_on: str = ""
    sha256: str = ""

    @property
    def spec(self) -> str:
        """``NAME@VERSION``."""
        return f"{self.name}@{self.version}"


@dataclass(frozen=True)
class Registry:
    """The published dataset versions of one registry file."""

    path: Path
    entries: tuple[DatasetEntry, ...]

    def names(self) -> list[str]:
        """The dataset names, sorted."""
        return sorted({e.name for e in self.entries})

    def versions(self, name: str) -> list[str]:
        """The versions of dataset ``name``, oldest first."""
        return sorted((e.version for e in self.entries if e.name == name), key=semver_key)

    def entry(self, name: str, version: str) -> DatasetEntry | None:
        """The entry of ``name`` at exactly ``version``, or None."""
        return next((e for e in self.entries if e.name == name and e.version == version),
                    None)

    def resolve(self, spec: str) -> DatasetEntry:
        """The entry for ``NAME@VERSION``, or for ``NAME`` its newest version (the newest
        release; a pre-release only when there is no release)."""
        name, version = parse_spec(spec)
        versions = self.versions(name)
        if not versions:
            raise ConfigError(f"unknown dataset or checkpoint {name!r} in {self.path}; valid "
                              "names are: "
                              f"{', '.join(self.names()) or '(none)'}")
        if version is None:
            releases = [v for v in versions if "-" not in v]
            version = (releases or versions)[-1]
        elif version not in versions:
            raise ConfigError(f"{name} has no version {version} in {self.path}; valid versions "
                              f"are: {', '.join(versions)}")
        entry = self.entry(name, version)
        assert entry is not None  # the version is one of versions(name)
        return entry


def published_check(name: str, version: str, content_hash: str,
                    registry: Registry | None = None) -> tuple[bool, str] | None:
    """Whether a generated file's arrays are the published ``name@version``'s bit for bit,
    and a line that says so; None when the registry records no content hash for it."""
    entry = (registry or load_registry()).entry(name, version)
    if entry is None or not entry.content_hash:
        return None
    if entry.content_hash == content_hash:
        return True, f"the published {entry.spec}, bit for bit (content hash {content_hash[:12]})"
    return False, (f"content hash {content_hash[:12]} is not the published {entry.spec}'s "
                   f"{entry.content_hash[:12]}: this code or this machine makes other bits "
                   "(grasp_bench/determinism.py says what is pinned)")


def load_registry(path: str | Path | None = None) -> Registry:
    """Read and check a registry file (default: the one shipped with grasp_bench)."""
    path = DEFAULT_REGISTRY if path is None else Path(path)
    return registry_from_dict(load_toml(path), path)


def registry_from_dict(data: dict[str, Any], path: Path) -> Registry:
    """Check a registry's parsed TOML (``path`` names it in errors) as :func:`load_registry`
    does."""
    unknown = sorted(set(data) - {"registry_version", "datasets", "checkpoints"})
    if unknown:
        raise ConfigError(f"{path}: unknown top-level key(s) {', '.join(unknown)}; valid keys "
                          "are: registry_version, datasets, checkpoints")
    if data.get("registry_version", REGISTRY_VERSION) != REGISTRY_VERSION:
        raise ConfigError(f"{path}: registry_version {data['registry_version']!r} is not "
                          f"supported (this grasp_bench reads {REGISTRY_VERSION})")
    datasets = data.get("datasets", {})
    if not isinstance(datasets, dict):
        raise ConfigError(f"{path}: 'datasets' must be a table of [datasets.\"NAME@VERSION\"]")
    entries = []
    for spec, table in datasets.items():
        where = f"{path}: datasets.\"{spec}\""
        try:
            name, version = parse_spec(spec)
        except ConfigError:
            raise ConfigError(f"{where}: the key must be NAME@VERSION with a semantic version "
                              "(e.g. grasp_bench-small@0.6.0)") from None
        if version is None:
            raise ConfigError(f"{where}: the key must name a version (NAME@VERSION)")
        t = from_dict(_Table, table, where)
        _check_mirrors(t.mirrors, t.files, where)
        names = [f.name for f in t.files]
        if len(set(names)) != len(names):
            raise ConfigError(f"{where}.files: a file name is listed twice")
        entries.append(DatasetEntry(
            name=name, version=version, description=t.description, licence=t.licence,
            mirrors=t.mirrors, files=t.files,
            citation=citation_from_table(t.citation, f"{where}.citation"), note=t.note,
            regenerate=t.regenerate, content_hash=t.content_hash, config_hash=t.config_hash))
    entries += _checkpoint_entries(data.get("checkpoints", {}), path)
    specs = [e.spec for e in entries]
    twice = sorted({s for s in specs if specs.count(s) > 1})
    if twice:
        raise ConfigError(f"{path}: {twice[0]} is both a dataset and a checkpoint; give one "
                          "of them another name")
    return Registry(path, tuple(entries))


def _check_mirrors(mirrors: tuple[str, ...], files: tuple[FileEntry, ...], where: str) -> None:
    """Mirrors only with the files they serve, each an http(s):// or file:// URL."""
    if mirrors and not files:
        raise ConfigError(f"{where}: mirrors are listed but no files; add the files (name, "
                          "size, sha256) that 'grasp-bench release' printed")
    for url in mirrors:
        if not re.match(r"(https?|file)://", url):
            raise ConfigError(f"{where}.mirrors: {url!r} is not an http(s):// or file:// URL")


def _checkpoint_entries(tables: Any, path: Path) -> list[DatasetEntry]:
    """The ``[checkpoints."NAME@VERSION"]`` tables of a registry, checked."""
    if not isinstance(tables, dict):
        raise ConfigError(f"{path}: 'checkpoints' must be a table of [checkpoints.\"NAME@"
                          "VERSION\"]")
    entries = []
    for spec, table in tables.items():
        where = f"{path}: checkpoints.\"{spec}\""
        try:
            name, version = parse_spec(spec)
        except ConfigError:
            name, version = "", None
        if version is None:
            raise ConfigError(f"{where}: the key must be NAME@VERSION with a semantic version "
                              "(e.g. graspcaps-tiny-seed0@0.1.0)")
        t = from_dict(_CheckpointTable, table, where)
        if not _SHA256.fullmatch(t.sha256) or not _SHA256.fullmatch(t.dataset_content_hash):
            raise ConfigError(f"{where}: sha256 and dataset_content_hash must be 64 lower-case "
                              "hex digits")
        if parse_spec(t.trained_on)[1] is None:
            raise ConfigError(f"{where}.trained_on: {t.trained_on!r} must be NAME@VERSION")
        if len(t.files) > 1 or any(f.sha256 != t.sha256 for f in t.files):
            raise ConfigError(f"{where}.files: a checkpoint is one file, whose sha256 is the "
                              "entry's sha256")
        _check_mirrors(t.mirrors, t.files, where)
        citation = (citation_from_table(t.citation, f"{where}.citation") if t.citation else
                    Citation("misc", re.sub(r"[^A-Za-z0-9_:.+-]", "-", f"{name}-{version}"),
                             (("title", f"{name}: a {t.model} checkpoint of grasp_bench, "
                                        f"version {version}"),)))
        entries.append(DatasetEntry(
            name=name, version=version, description=t.description, licence=t.licence,
            mirrors=t.mirrors, files=t.files, citation=citation, note=t.note,
            regenerate=t.regenerate, kind="checkpoint", model=t.model,
            trained_on=t.trained_on, sha256=t.sha256))
    return entries


def cite(spec: str, registry: str | Path | Registry | None = None) -> str:
    """BibTeX for dataset ``spec`` (from the registry) followed by the GraspCaps thesis."""
    reg = registry if isinstance(registry, Registry) else load_registry(registry)
    entry = reg.resolve(spec)
    return entry.citation.bibtex() + "\n" + THESIS_NOTE + THESIS.bibtex()
