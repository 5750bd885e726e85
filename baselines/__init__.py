"""The benchmark's reference baselines (GraspCaps and its ablation). They use grasp_bench's
public API only, as an outside team's model would."""

import grasp_bench  # noqa: F401  (first: it pins numpy's CPU-dependent code before torch loads numpy)
