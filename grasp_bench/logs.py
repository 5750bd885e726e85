"""Logging set-up and progress bars, shared by every long-running stage."""

from __future__ import annotations

import logging
import os
import sys
import time
from collections.abc import Iterable, Iterator
from typing import TypeVar

from grasp_bench.errors import ConfigError

T = TypeVar("T")

LOGGER_NAME = "grasp_bench"


def get_logger(name: str) -> logging.Logger:
    """The logger for module ``name`` (e.g. ``grasp_bench.objects.catalogue``)."""
    return logging.getLogger(name)


def configure(verbosity: int = 0) -> None:
    """Send grasp_bench's log records to stderr: 0 warnings, 1 info, 2 or more debug."""
    level = logging.WARNING if verbosity <= 0 else logging.INFO if verbosity == 1 else logging.DEBUG
    logger = logging.getLogger(LOGGER_NAME)
    logger.setLevel(level)
    if not logger.handlers:
        handler = logging.StreamHandler(sys.stderr)
        handler.setFormatter(logging.Formatter("%(levelname)s %(name)s: %(message)s"))
        logger.addHandler(handler)


#: Seconds between the plain progress lines written when stderr is not a terminal.
PLAIN_EVERY_S = 60.0


def _plain_every() -> float:
    """``GRASP_BENCH_PROGRESS_EVERY`` (seconds between plain progress lines), default 60."""
    raw = os.environ.get("GRASP_BENCH_PROGRESS_EVERY")
    if raw is None:
        return PLAIN_EVERY_S
    try:
        every = float(raw)
    except ValueError:
        every = float("nan")
    if not every >= 0:
        raise ConfigError(f"GRASP_BENCH_PROGRESS_EVERY is {raw!r}: expected seconds between "
                          f"progress lines, a number >= 0 (e.g. 60); unset it for the default")
    return every


def _plain(iterable: Iterable[T], total: int | None, desc: str, unit: str,
           every: float) -> Iterator[T]:
    """Yield from ``iterable``, writing ``desc: done/total units (p %), elapsed, ETA`` to
    stderr at most once every ``every`` seconds, and a last line if any was written (a log
    file or a pipe gets lines, not a bar's carriage returns; a short job writes nothing)."""
    start = last = time.monotonic()
    done, shown = 0, -1  # shown: the count of the last line written (-1: none yet)
    label = desc or "progress"

    def line(now: float) -> str:
        elapsed = now - start
        if total:
            eta = elapsed / done * (total - done) if done else float("nan")
            eta_s = f", ETA {eta:,.0f} s" if done else ""
            return (f"{label}: {done:,}/{total:,} {unit} ({100 * done / total:.0f} %), "
                    f"{elapsed:,.0f} s{eta_s}")
        return f"{label}: {done:,} {unit}, {elapsed:,.0f} s"

    for item in iterable:
        yield item
        done += 1
        now = time.monotonic()
        if now - last >= every:
            print(line(now), file=sys.stderr, flush=True)
            last, shown = now, done
    if 0 <= shown < done:
        print(line(time.monotonic()), file=sys.stderr, flush=True)


def progress(
    iterable: Iterable[T], *, total: int | None = None, desc: str = "", unit: str = "it"
) -> Iterator[T]:
    """Wrap ``iterable`` in a tqdm bar on stderr (rate and ETA shown).

    On a terminal, a bar; when stderr is a file or a pipe (``nohup``, a job scheduler's log),
    a plain line at most every ``GRASP_BENCH_PROGRESS_EVERY`` seconds (default 60), so an hour's
    training says how far it is; nothing at all when ``GRASP_BENCH_NO_PROGRESS`` is set.
    """
    if os.environ.get("GRASP_BENCH_NO_PROGRESS"):
        yield from iterable
        return
    if not sys.stderr.isatty():
        if total is None and hasattr(iterable, "__len__"):
            total = len(iterable)  # type: ignore[arg-type]
        yield from _plain(iterable, total, desc, unit, _plain_every())
        return
    from tqdm import tqdm

    yield from tqdm(iterable, total=total, desc=desc, unit=unit, leave=False)
