"""Frozen configuration: loading dataclass configs from TOML presets, and their stable hash.

Every stage takes one frozen dataclass. Presets are TOML files; loading checks every key
against the dataclass, so a typo is a one-line error that lists the valid keys. The hash of a
config is the sha256 of its canonical JSON, stored with every output it produced.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import sys
import types
import typing
from collections.abc import Mapping
from pathlib import Path
from typing import Any, TypeVar

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - exercised only on Python 3.10
    import tomli as tomllib

from grasp_bench.errors import ConfigError

T = TypeVar("T")

#: Folder of the presets shipped inside the package.
PRESET_DIR = Path(__file__).with_name("presets")


def load_toml(path: str | Path) -> dict[str, Any]:
    """Read a TOML file, turning a missing or malformed file into a one-line ConfigError."""
    from grasp_bench.errors import GraspBenchError
    from grasp_bench.files import read_bytes_capped

    path = Path(path)
    try:
        return tomllib.loads(read_bytes_capped(path, "file", 16 * 1024 * 1024).decode())
    except GraspBenchError as exc:
        raise ConfigError(str(exc)) from None
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise ConfigError(f"{path}: not valid TOML ({exc})") from None
    except OSError as exc:
        raise ConfigError(f"{path}: cannot be read ({exc.strerror or exc})") from None


def load_json(path: str | Path, what: str = "file") -> dict[str, Any]:
    """Read a JSON object from a file; a missing, unreadable or malformed file, or one that
    holds something other than an object, is a one-line ConfigError naming ``what`` it is."""
    import json

    from grasp_bench.errors import GraspBenchError
    from grasp_bench.files import read_bytes_capped

    path = Path(path)
    if not path.exists():
        raise ConfigError(f"{path}: {what} not found")
    try:
        data = json.loads(read_bytes_capped(path, what).decode())
    except GraspBenchError as exc:
        raise ConfigError(str(exc)) from None
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise ConfigError(f"{path}: {what} is not valid JSON ({exc})") from None
    except OSError as exc:
        raise ConfigError(f"{path}: {what} cannot be read ({exc.strerror or exc})") from None
    if not isinstance(data, dict):
        raise ConfigError(f"{path}: {what} must be a JSON object")
    return data


def from_dict(cls: type[T], data: Mapping[str, Any], where: str = "config") -> T:
    """Build the frozen dataclass ``cls`` from a mapping, checking keys and types.

    Nested dataclasses, tuples (from TOML arrays) and mappings are converted recursively.
    Missing keys take the dataclass defaults; unknown keys are an error naming the valid ones.
    """
    if not dataclasses.is_dataclass(cls):
        raise TypeError(f"{cls!r} is not a dataclass")
    if not isinstance(data, Mapping):
        raise ConfigError(f"{where}: expected a table, found {type(data).__name__}")
    fields = {f.name: f for f in dataclasses.fields(cls)}
    unknown = sorted(set(data) - set(fields))
    if unknown:
        raise ConfigError(
            f"{where}: unknown key(s) {', '.join(unknown)}; valid keys are: {', '.join(fields)}"
        )
    hints = typing.get_type_hints(cls)
    kwargs = {}
    for name, value in data.items():
        kwargs[name] = _convert(hints[name], value, f"{where}.{name}")
    try:
        return cls(**kwargs)
    except (TypeError, ValueError) as exc:
        raise ConfigError(f"{where}: {exc}") from None


def _convert(tp: Any, value: Any, where: str) -> Any:
    origin = typing.get_origin(tp)
    args = typing.get_args(tp)
    if dataclasses.is_dataclass(tp) and isinstance(tp, type):
        return from_dict(tp, value, where)
    if origin in (typing.Union, types.UnionType):
        if value is None and type(None) in args:
            return None
        errors = []
        for arg in args:
            if arg is type(None):
                continue
            try:
                return _convert(arg, value, where)
            except ConfigError as exc:
                errors.append(str(exc))
        raise ConfigError(errors[0] if errors else f"{where}: bad value {value!r}")
    if origin is tuple:
        if not isinstance(value, (list, tuple)):
            raise ConfigError(f"{where}: expected an array, found {value!r}")
        if len(args) == 2 and args[1] is Ellipsis:
            return tuple(_convert(args[0], v, f"{where}[{i}]") for i, v in enumerate(value))
        if len(args) != len(value):
            raise ConfigError(f"{where}: expected {len(args)} values, found {len(value)}")
        pairs = enumerate(zip(args, value, strict=True))
        return tuple(_convert(a, v, f"{where}[{i}]") for i, (a, v) in pairs)
    if origin in (dict, Mapping) or tp is dict:
        if not isinstance(value, Mapping):
            raise ConfigError(f"{where}: expected a table, found {value!r}")
        kt, vt = args if args else (str, Any)
        return {_convert(kt, k, where): _convert(vt, v, f"{where}.{k}") for k, v in value.items()}
    if tp is Any:
        return value
    if tp is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ConfigError(f"{where}: expected a number, found {value!r}")
        if value != value or value in (float("inf"), float("-inf")):
            raise ConfigError(f"{where}: expected a finite number, found {value!r}")
        return float(value)
    if tp is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(f"{where}: expected an integer, found {value!r}")
        return value
    if tp is bool:
        if not isinstance(value, bool):
            raise ConfigError(f"{where}: expected true or false, found {value!r}")
        return value
    if tp is str:
        if not isinstance(value, str):
            raise ConfigError(f"{where}: expected a string, found {value!r}")
        return value
    return value


def to_dict(cfg: Any) -> dict[str, Any]:
    """The config as plain JSON-able data (tuples become lists)."""
    return json.loads(canonical_json(cfg))


def canonical_json(cfg: Any) -> str:
    """Canonical JSON of a config: sorted keys, no whitespace, floats in shortest repr."""
    is_instance = dataclasses.is_dataclass(cfg) and not isinstance(cfg, type)
    data = dataclasses.asdict(cfg) if is_instance else cfg
    return json.dumps(data, sort_keys=True, separators=(",", ":"), allow_nan=False)


def config_hash(cfg: Any) -> str:
    """Stable sha256 (hex) of a config; equal configs hash equally on every machine."""
    return hashlib.sha256(canonical_json(cfg).encode()).hexdigest()


def require(ok: bool, message: str) -> None:
    """For a config's ``__post_init__``: raise ValueError(message) unless ``ok``."""
    if not ok:
        raise ValueError(message)


def load_preset(cls: type[T], name_or_path: str | Path, kind: str) -> T:
    """Load ``cls`` from a shipped preset ``presets/{kind}-{name}.toml`` or from a TOML path.

    An unknown preset name is an error that lists the shipped ones. Configs check their own
    values in ``__post_init__`` (raising ValueError, reported as a ConfigError).
    """
    text = str(name_or_path)
    # A path only when it looks like one: a folder called "default" in the working directory
    # must not shadow the preset of that name.
    if text.endswith(".toml") or "/" in text or "\\" in text:
        return from_dict(cls, load_toml(text), text)
    path = PRESET_DIR / f"{kind}-{name_or_path}.toml"
    if not path.exists():
        valid = sorted(p.stem[len(kind) + 1 :] for p in PRESET_DIR.glob(f"{kind}-*.toml"))
        raise ConfigError(
            f"unknown {kind} preset {str(name_or_path)!r}; valid presets are: "
            f"{', '.join(valid) or '(none)'} (or give a path to a .toml file)"
        )
    return from_dict(cls, load_toml(path), f"{kind} preset {name_or_path}")
