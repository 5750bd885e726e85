"""Per-item seeds: keyed by identity, stable across releases (a dataset's bytes depend on it)."""

from __future__ import annotations

import hashlib

import numpy as np

from grasp_bench.seeds import name_key, seed_for


def test_seed_depends_on_identity_only():
    a = seed_for(1, "mug_01", 0).generate_state(4)
    assert np.array_equal(a, seed_for(1, "mug_01", 0).generate_state(4))
    for other in (seed_for(2, "mug_01", 0), seed_for(1, "mug_02", 0), seed_for(1, "mug_01", 1)):
        assert not np.array_equal(a, other.generate_state(4))


def test_seeds_are_pinned():
    # Changing these changes every published catalogue and dataset: bump versions if you must.
    assert int(seed_for(2023, "mug_01").generate_state(1)[0]) == 566977821
    assert int(seed_for(7, "can_01", 3).generate_state(1)[0]) == 1955978799
    assert name_key("mug_01") == int.from_bytes(hashlib.sha256(b"mug_01").digest()[:8], "little")
