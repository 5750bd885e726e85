"""Per-item random seeds keyed by identity (DESIGN §3): an item's draws depend on its name and
index, never on the order it is made in or the worker that makes it."""

from __future__ import annotations

import hashlib

import numpy as np


def name_key(name: str) -> int:
    """A stable 64-bit integer for a name: the first 8 bytes of its sha256, little-endian."""
    return int.from_bytes(hashlib.sha256(name.encode()).digest()[:8], "little")


def seed_for(master_seed: int, *identity: str | int) -> np.random.SeedSequence:
    """The seed sequence of the item with this identity under ``master_seed``.

    Each part of the identity becomes one word of the spawn key: names by ``name_key``,
    integers (capture indices) as they are.
    """
    key = tuple(name_key(p) if isinstance(p, str) else int(p) for p in identity)
    return np.random.SeedSequence(master_seed, spawn_key=key)
