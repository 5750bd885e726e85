"""grasp_bench: reproducible datasets, baselines and scoring for 6-DoF grasping of familiar objects.

The package is imported lazily: importing ``grasp_bench`` loads no heavy dependency, so the
command line starts instantly. Each stage of the pipeline is a subpackage
(``docs/ARCHITECTURE.md``); ``grasp_bench.api`` is the declared public API.
"""

from __future__ import annotations

from grasp_bench import determinism

# Before anything imports numpy: the same bits on every x86-64 machine (grasp_bench/determinism).
determinism.pin()

__version__ = "0.1.0"

__all__ = ["__version__"]
