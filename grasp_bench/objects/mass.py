"""Mass properties of a mesh: volume, centre of mass and inertia, of a solid or of a hollow
shell."""

from __future__ import annotations

from typing import Any

import numpy as np

from grasp_bench.errors import BadMeshError

__all__ = ["mass_properties", "mesh_inertia"]


def mass_properties(mesh: Any, shell: float = 0.0) -> tuple[float, np.ndarray, np.ndarray]:
    """(volume m^3, centre of mass (3,), inertia tensor about it (3, 3) at unit density) of
    the solid ``mesh`` or, with ``shell`` > 0 (m), of it hollowed to a wall of that
    thickness: the solid less its inward offset (every vertex moved ``shell`` along its
    normal), as for a bottle or a cup scanned as one closed surface. The offset is exact on
    flat faces and thinner by up to a factor sqrt(3) at a cube's corners; a wall thicker
    than the object's curvature allows folds the offset over; a fold that leaves no inner
    volume is refused."""
    import trimesh

    def origin_moments(m: Any) -> tuple[float, np.ndarray, np.ndarray]:
        vol, com = float(m.volume), np.asarray(m.center_mass, dtype=np.float64)
        tensor = np.asarray(m.moment_inertia, dtype=np.float64) * (vol / max(m.mass, 1e-30))
        shift = vol * (float(com @ com) * np.eye(3) - np.outer(com, com))
        return vol, vol * com, tensor + shift  # volume, first moment, tensor about 0

    if shell <= 0:  # the solid as trimesh gives it (no round trip: the same bits as ever)
        vol = float(mesh.volume)
        tensor = np.asarray(mesh.moment_inertia, dtype=np.float64) * (vol / max(mesh.mass,
                                                                               1e-30))
        return vol, np.asarray(mesh.center_mass, dtype=np.float64), tensor
    vol, first, tensor = origin_moments(mesh)
    inner = trimesh.Trimesh(np.asarray(mesh.vertices) - shell * mesh.vertex_normals,
                            np.asarray(mesh.faces), process=False)
    iv, ifirst, itensor = origin_moments(inner)
    if not 0 < iv < vol:
        raise BadMeshError(f"a shell of {shell * 1000:.3g} mm is thicker than the object "
                           "allows (its inner surface folds over); give a thinner shell")
    vol, first, tensor = vol - iv, first - ifirst, tensor - itensor
    com = first / vol
    return vol, com, tensor - vol * (float(com @ com) * np.eye(3) - np.outer(com, com))


def mesh_inertia(mesh: Any, mass: float, shell: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """Principal moments (3,) kg m^2 and axes (3, 3, columns) of ``mesh`` of ``mass``: a
    solid, or hollow with walls ``shell`` thick (mass_properties)."""
    if shell <= 0:  # unchanged arithmetic, so that solid objects simulate bit for bit as before
        tensor = np.asarray(mesh.moment_inertia, dtype=np.float64) * (mass / max(mesh.mass,
                                                                                 1e-30))
    else:
        vol, _, tensor = mass_properties(mesh, shell)
        tensor = tensor * (mass / vol)
    moments, axes = np.linalg.eigh(tensor)
    if np.linalg.det(axes) < 0:
        axes[:, 2] *= -1.0
    return np.maximum(moments, 1e-9), axes
