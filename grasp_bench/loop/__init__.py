"""The clutter protocols in the loop: a policy sees a capture, its top grasp is executed, the
scene it sees next is what is left (docs/stages/loop.md)."""

from grasp_bench.loop.policy import Grasps, Observation, Policy, Truth

__all__ = ["Grasps", "Observation", "Policy", "Truth"]
