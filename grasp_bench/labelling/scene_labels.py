"""Grasp labels for every object of a clutter scene: the annealer of labelling/annealing.py
run on each instance's points, with collisions checked against the table and every object
of the scene (their true meshes in "true" mode, the whole scene cloud carved solid in "cloud"
mode), so that a grasp whose fingers or palm would meet a neighbour is never kept.

The fitness factors are computed from the instance's own points (the fraction between the
fingers, the contacts, the normals, the distance to *its* centre); the neighbours enter only
as obstacles.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from grasp_bench.labelling.annealing import AnnealConfig, Labels, cloud_mesh, label_cloud
from grasp_bench.simulation.collision import CollisionScene, merge_meshes

if TYPE_CHECKING:
    from collections.abc import Sequence


@dataclass(frozen=True)
class SceneLabels:
    """Each object's labels (``per_object[i]``, None for an object with fewer than
    ``min_points`` points in the cloud) with ``index`` mapped to the scene cloud's points."""

    per_object: tuple[Labels | None, ...]

    def kept_count(self) -> int:
        return int(sum(int(lab.kept.sum()) for lab in self.per_object if lab is not None))


def scene_collision(cfg: AnnealConfig, points: np.ndarray, normals: np.ndarray,
                    instance: np.ndarray, true_meshes: Sequence[tuple[np.ndarray, np.ndarray]]
                    | None, camera_position: np.ndarray | None) -> CollisionScene:
    """The obstacles of a scene: the table and every object's true mesh (world frame) in
    "true" mode, or the carved mesh of the scene cloud's object points in "cloud" mode."""
    if cfg.collision_mesh == "true":
        if true_meshes is None:
            raise ValueError("collision_mesh 'true' needs the scene's true meshes")
        v, f, _ = merge_meshes(true_meshes)
        return CollisionScene(v, f)
    if camera_position is None:
        raise ValueError("collision_mesh 'cloud' needs the camera position")
    obj = np.asarray(instance) >= 0
    v, f = cloud_mesh(points[obj], normals[obj], camera_position)
    return CollisionScene(v, f)


def label_scene(points: np.ndarray, normals: np.ndarray, instance: np.ndarray,
                n_objects: int, cfg: AnnealConfig, seed: np.random.SeedSequence, *,
                true_meshes: Sequence[tuple[np.ndarray, np.ndarray]] | None = None,
                camera_position: np.ndarray | None = None, min_points: int = 32
                ) -> SceneLabels:
    """Label each object of a scene cloud (points, normals (n, 3), instance (n,)) with
    ``cfg.n_grasps`` annealed grasps. Object i draws from child i of ``seed``, so an object's
    labels do not depend on how many objects came before it."""
    pts = np.asarray(points, dtype=np.float64)
    nrm = np.asarray(normals, dtype=np.float64)
    inst = np.asarray(instance, dtype=np.int64)
    collision = scene_collision(cfg, pts, nrm, inst, true_meshes, camera_position)
    out: list[Labels | None] = []
    for i, child in enumerate(seed.spawn(n_objects)):
        rows = np.flatnonzero(inst == i)
        if len(rows) < min_points:
            out.append(None)
            continue
        lab = label_cloud(pts[rows], nrm[rows], cfg, np.random.default_rng(child),
                          collision=collision)
        out.append(Labels(**{**lab.__dict__, "index": rows[lab.index]}))
    return SceneLabels(tuple(out))
