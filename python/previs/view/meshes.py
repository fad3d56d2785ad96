"""The source meshes of a scene's parts, drawn over their atoms where the atoms are now.

A component of ``shape = "mesh"`` or a primitive (:func:`previs.scene.source_mesh`) and each link
of a ``[[robot]]`` (:attr:`previs.urdf.Robot.meshes`) have a triangle mesh where their atoms were
built. A part's atoms move and bend; its mesh is carried by the rigid motion that best fits them
(Kabsch: the rotation and shift of least squares from the atoms at round 0), so a stiff link's
mesh follows it exactly and a soft part's mesh shows its mean motion, not its bending. The live
view (a checkbox) and ``previs render --mesh`` draw them half-transparent.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..control.motors import kabsch

__all__ = ["MeshOverlay", "PlacedMesh"]


@dataclass
class PlacedMesh:
    """One part's mesh: ``vertices`` (V, 3) about the atoms' centre at round 0, ``faces`` (F, 3),
    and where it is now: ``rotation`` (3, 3) and ``centre`` (3,) (vertices drawn at
    ``vertices @ rotation.T + centre``)."""

    name: str
    vertices: np.ndarray
    faces: np.ndarray
    rotation: np.ndarray
    centre: np.ndarray

    def placed(self) -> np.ndarray:
        return self.vertices @ self.rotation.T + self.centre


class MeshOverlay:
    """The meshes of a scene's parts, each tied to its atoms: :meth:`of` builds it from a scene
    (None where no part has a mesh), :meth:`at` places every mesh for the atoms' positions now."""

    def __init__(self, meshes: Mapping[str, Any], names: Mapping[str, np.ndarray], p0: np.ndarray) -> None:
        self._parts = []
        for name, m in meshes.items():
            atoms = np.asarray(names[name], np.int64)
            if len(atoms) == 0:
                continue
            q = np.asarray(p0, float)[atoms]
            c = q.mean(axis=0)
            self._parts.append(
                (atoms, q - c, np.asarray(m.vertices, float) - c, np.asarray(m.faces, np.int64), c)
            )
        self.names = [n for n in meshes if len(names[n])]

    @classmethod
    def of(cls, scene: Any, names: Mapping[str, np.ndarray], p0: np.ndarray) -> MeshOverlay | None:
        """The overlay of ``scene``'s geometry components and robot links, or None if it has none
        (or the scene is not known: a trajectory opened alone)."""
        if scene is None:
            return None
        from ..scene import source_mesh

        meshes: dict[str, Any] = {}
        for c in scene.components.values():
            m = source_mesh(c)
            if m is not None:
                meshes[c.name] = m
        for rb in getattr(scene, "robots", []):
            meshes.update(rb.meshes)
        meshes = {k: v for k, v in meshes.items() if k in names}
        return cls(meshes, names, p0) if meshes else None

    def at(self, positions: np.ndarray) -> list[PlacedMesh]:
        p = np.asarray(positions, float)
        out = []
        for name, (atoms, ref, verts, faces, _) in zip(self.names, self._parts):
            q = p[atoms]
            R = kabsch(ref, q) if len(atoms) >= 3 else np.eye(3)
            out.append(PlacedMesh(name, verts, faces, R, q.mean(axis=0)))
        return out
