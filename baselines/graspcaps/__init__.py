"""GraspCaps (the thesis' network) and its ablation without the capsule module."""
