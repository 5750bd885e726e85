"""Pictures of meshes, clouds and grasps: renders and contact sheets."""
