"""The ``grasp-bench`` command line: a thin click layer that parses options, calls one library
function, and prints a short summary (or JSON with ``--json``).

Heavy modules are imported inside the commands, so ``grasp-bench --help`` starts instantly.
Every GraspBenchError becomes one line on stderr and exit code 2. The options two commands
share are declared once, in ``options``. The commands are grouped by the stage they drive;
importing each module registers its commands on ``main``.
"""

from __future__ import annotations

from grasp_bench.cli import (
    data,
    labelling,
    loop,
    objects,
    publishing,
    scoring,
    sensing,
)
from grasp_bench.cli.base import EXIT_USER_ERROR, main

__all__ = ["EXIT_USER_ERROR", "data", "labelling", "loop", "main", "objects", "publishing",
           "scoring", "sensing"]
