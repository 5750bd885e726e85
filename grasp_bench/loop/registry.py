"""How the command line finds a policy by name (``load_policy``):

- a reference (loop/reference_policies.py): ``oracle``, ``heuristic``, ``constant``,
  ``random``;
- an installed one, by its name in the entry-point group ``grasp_bench.policies`` (the
  mechanism ``grasp_bench.baselines`` uses), whose object is a factory called with the
  ``--option KEY=VALUE`` settings as strings;
- ``module:factory``, a factory importable from the working directory, called the same way.
"""

from __future__ import annotations

import importlib
import os
import sys
from collections.abc import Callable, Mapping
from typing import Any

from grasp_bench.errors import ConfigError

#: The entry-point group that installed policies are found in.
POLICY_GROUP = "grasp_bench.policies"


def load_policy(spec: str, options: Mapping[str, str] | None = None) -> Any:
    """The policy ``spec`` names (see the module), made with ``options``."""
    from grasp_bench.loop.reference_policies import REFERENCE_POLICIES, reference_policy

    opts = dict(options or {})
    if spec in REFERENCE_POLICIES:
        return reference_policy(spec, opts)
    factory = _factory(spec)
    try:
        policy = factory(**opts)
    except TypeError as exc:
        raise ConfigError(f"policy {spec!r} does not take these options "
                          f"({', '.join(sorted(opts)) or 'none'}): {exc}") from None
    if not callable(policy):
        raise ConfigError(f"policy {spec!r}: its factory returned {type(policy).__name__}, "
                          "not a callable policy (see docs/stages/loop.md)")
    if not isinstance(getattr(policy, "name", None), str):
        raise ConfigError(f"policy {spec!r} has no name; give it a `name` string attribute")
    return policy


def _factory(spec: str) -> Callable[..., Any]:
    from importlib.metadata import entry_points

    from grasp_bench.loop.reference_policies import REFERENCE_POLICIES

    found = {ep.name: ep for ep in entry_points(group=POLICY_GROUP)}
    if spec in found:
        return found[spec].load()
    module, colon, attr = spec.partition(":")
    if colon and os.getcwd() not in sys.path:
        sys.path.insert(0, os.getcwd())  # MODULE:FACTORY is looked for where the command runs
    if not (colon and module and attr):
        known = sorted(set(REFERENCE_POLICIES) | set(found))
        raise ConfigError(f"unknown policy {spec!r}; give one of {', '.join(known)} or "
                          "MODULE:FACTORY")
    try:
        obj = getattr(importlib.import_module(module), attr)
    except (ImportError, AttributeError) as exc:
        raise ConfigError(f"policy {spec!r}: cannot import {attr!r} from {module!r} ({exc}); "
                          "run from the folder that holds the module") from None
    if not callable(obj):
        raise ConfigError(f"policy {spec!r} is not a factory (a callable)")
    return obj
