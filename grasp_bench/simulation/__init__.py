"""The simulated world: the gripper, collision checks, pybullet physics and the grasp trial."""
