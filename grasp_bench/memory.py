"""How many bytes a reader may allocate for what a file declares: the least of half the
machine's physical memory, what the process's address-space limit (``RLIMIT_AS``) leaves
above what it already maps, and what its cgroup's memory limit leaves above what the group
uses. A damaged file can declare 10^9 rows while holding none; readers compare what it
declares with this before reading a byte, so that the answer is one line, not a MemoryError."""

from __future__ import annotations

import os
import resource
from pathlib import Path

#: Kept free of the limits for the reader's own copies and the interpreter.
HEADROOM = 256 << 20


def memory_budget() -> int:
    """Bytes a reader may allocate now (at least 0)."""
    limits = [_physical() // 2]
    soft, _ = resource.getrlimit(resource.RLIMIT_AS)
    if soft != resource.RLIM_INFINITY:
        limits.append(soft - _mapped() - HEADROOM)
    cgroup = _cgroup_left()
    if cgroup is not None:
        limits.append(cgroup - HEADROOM)
    return max(0, min(limits))


def _physical() -> int:
    try:
        return os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")
    except (ValueError, OSError, AttributeError):  # pragma: no cover - not POSIX
        return 16 << 30


def _mapped() -> int:
    """This process's address space in bytes (VmSize), 0 where /proc does not say."""
    try:
        for line in Path("/proc/self/status").read_text().splitlines():
            if line.startswith("VmSize:"):
                return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    return 0


def _cgroup_left() -> int | None:
    """What the cgroup v2 memory limit leaves (memory.max - memory.current), None if none."""
    try:
        line = Path("/proc/self/cgroup").read_text().splitlines()[0]
        group = Path("/sys/fs/cgroup") / line.partition("::")[2].lstrip("/")
        top = (group / "memory.max").read_text().strip()
        if top == "max":
            return None
        return int(top) - int((group / "memory.current").read_text().strip())
    except (OSError, ValueError, IndexError):
        return None


def too_large(declared: int, what: str) -> str | None:
    """The one-line reason a reader refuses ``declared`` bytes of ``what``, or None."""
    budget = memory_budget()
    if declared <= budget:
        return None
    return (f"{what} declare {declared / 2**30:.3g} GiB, more than this process may allocate "
            f"({budget / 2**30:.3g} GiB: its memory limit, address-space limit or half the "
            "machine's memory); the file is damaged or not one of ours, or raise the limit")
