"""The vehicle mesh and the builder that makes one: materials, the loft, wheels, windows, decals.

A :class:`Mesh` is one vehicle class's polygons, built by a :class:`MeshBuilder` from a few numbers
(no model files). The builder's parts:

- :meth:`MeshBuilder.loft`: cross-section rings at stations along the length joined by quads, so a
  body has rounded shoulders, a raked screen, side windows between pillars (a window is a
  body-coloured frame round inset glass);
- :meth:`MeshBuilder.box`: a closed box (underbody, mirrors, a cargo box, a rider);
- *decals*, flat polygons a centimetre off the surface they sit on, drawn after the body:
  :meth:`MeshBuilder.inset` (glass in a window quad), :meth:`MeshBuilder.front_quad` (lamps,
  grille, number plates) and :meth:`MeshBuilder.wheel` (arch, tyre, hub).

Points are in units of the pose's length, width and height (``x`` forward with the front bumper
at 0 and the rear at -1, ``y`` to the left in [-0.5, 0.5], ``z`` up in [0, 1]), so a mesh fits any
vehicle size. Every face is a convex polygon padded to :data:`MAX_VERTICES` points (repeating its
last point), with a material (one of :data:`MATERIALS`) and an outward normal computed at the
class's nominal size. The classes themselves are in :mod:`signalsight.vision.render.vehicles`.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

__all__ = [
    "BODY",
    "CARGO",
    "CLOTHES",
    "GLASS",
    "HEAD",
    "HUB",
    "MATERIALS",
    "MAX_VERTICES",
    "PLASTIC",
    "PLATE",
    "SKY_GLASS",
    "TAIL",
    "TYRE",
    "Mesh",
    "MeshBuilder",
]

MAX_VERTICES = 10

# material ids: (name, albedo RGB or None for the body colour, specular strength)
MATERIALS: tuple[tuple[str, tuple[int, int, int] | None, float], ...] = (
    ("body", None, 0.55),
    ("glass", (34, 42, 52), 0.9),
    ("tyre", (22, 22, 24), 0.0),
    ("plastic", (38, 38, 40), 0.1),
    ("head_lamp", (205, 210, 214), 0.6),
    ("tail_lamp", (150, 26, 30), 0.4),
    ("plate", (226, 226, 214), 0.1),
    ("hub", (150, 152, 156), 0.4),
    ("cargo", (218, 218, 212), 0.25),
    ("clothes", (46, 48, 62), 0.0),
    ("sky_glass", (96, 112, 134), 1.0),  # the upper windscreen mirroring the sky
)
BODY, GLASS, TYRE, PLASTIC, HEAD, TAIL, PLATE, HUB, CARGO, CLOTHES, SKY_GLASS = range(
    len(MATERIALS)
)


@dataclass(frozen=True)
class Mesh:
    """One vehicle class's polygons.

    Attributes:
        kind: the class (one of :data:`~signalsight.vision.render.vehicles.VEHICLE_KINDS`).
        points: ``(P, 3)`` local points (units of length, width, height).
        faces: ``(F, MAX_VERTICES)`` point indices, each a convex polygon (padded).
        material: ``(F,)`` material id per face.
        normal: ``(F, 3)`` outward local normal per face (unit, at the nominal size).
        decal: ``(F,)`` True for decals, drawn after all body faces of the vehicle.
        centre_weights: ``(F, P)`` averaging matrix: face centres = ``centre_weights @ points``.
    """

    kind: str
    points: np.ndarray
    faces: np.ndarray
    material: np.ndarray
    normal: np.ndarray
    decal: np.ndarray
    centre_weights: np.ndarray

    @property
    def lit(self) -> np.ndarray:
        """``(F,)`` True for head- and tail-lamp faces (they glow at night)."""
        return self._lamps[0]

    @property
    def head(self) -> np.ndarray:
        """``(F,)`` True for head-lamp faces."""
        return self._lamps[1]

    @functools.cached_property
    def _lamps(self) -> tuple[np.ndarray, np.ndarray]:
        return (self.material == HEAD) | (self.material == TAIL), self.material == HEAD


class MeshBuilder:
    """Collects points and faces; normals are oriented away from each part's centre.

    Args:
        kind: the class the mesh is of (kept on the built :class:`Mesh`).
        size_m: the class's nominal ``(length, width, height)`` in metres: the normals are
            computed at this size.

    >>> b = MeshBuilder("box", (2.0, 1.0, 1.0))
    >>> b.box(-1.0, 0.0, -0.5, 0.5, 0.0, 1.0, BODY, bottom=True)
    >>> mesh = b.build()
    >>> mesh.points.shape, mesh.faces.shape
    ((8, 3), (6, 10))
    """

    def __init__(self, kind: str, size_m: tuple[float, float, float]) -> None:
        self.kind = kind
        self.scale = np.array(size_m, float)
        self.points: list[tuple[float, float, float]] = []
        self.faces: list[list[int]] = []
        self.material: list[int] = []
        self.normals: list[np.ndarray] = []
        self.decal: list[bool] = []

    def _add_points(self, pts: Sequence[Sequence[float]] | Sequence[np.ndarray]) -> list[int]:
        base = len(self.points)
        self.points.extend((float(p[0]), float(p[1]), float(p[2])) for p in pts)
        return list(range(base, base + len(pts)))

    def _normal(self, idx: Sequence[int]) -> np.ndarray:
        p = np.array([self.points[i] for i in idx]) * self.scale
        n = np.zeros(3)
        for a, b in zip(p, np.roll(p, -1, axis=0), strict=True):  # Newell's method
            n += np.array(
                [(a[1] - b[1]) * (a[2] + b[2]), (a[2] - b[2]) * (a[0] + b[0]), 0.0]
            ) + np.array([0.0, 0.0, (a[0] - b[0]) * (a[1] + b[1])])
        norm = np.linalg.norm(n)
        return n / norm if norm > 1e-12 else n

    def face(
        self,
        idx: Sequence[int],
        material: int,
        *,
        outward_from: np.ndarray | None = None,
        normal: Sequence[float] | np.ndarray | None = None,
        decal: bool = False,
    ) -> None:
        idx = [i for k, i in enumerate(idx) if k == 0 or self.points[i] != self.points[idx[k - 1]]]
        if len(idx) > 2 and self.points[idx[0]] == self.points[idx[-1]]:
            idx = idx[:-1]
        if len(idx) < 3:
            return
        n = np.asarray(normal, float) if normal is not None else self._normal(idx)
        if np.linalg.norm(n) < 1e-9:
            return  # degenerate (zero-area) face
        if outward_from is not None:
            centre = np.mean([self.points[i] for i in idx], axis=0) * self.scale
            if np.dot(n, centre - outward_from * self.scale) < 0:
                n = -n
        self.faces.append(list(idx))
        self.material.append(material)
        self.normals.append(n / np.linalg.norm(n))
        self.decal.append(decal)

    def loft(
        self,
        stations: Sequence[tuple[float, float, float, float, float, float]],
        side_material: Sequence[int],
        top_material: Sequence[int],
        *,
        front: int | None = BODY,
        rear: int | None = BODY,
        top_reflect: bool = True,
    ) -> None:
        """Rings at ``(x, z_bottom, z_belt, z_top, y_body, y_top)``; segment ``i`` (between
        stations ``i`` and ``i + 1``) gets ``side_material[i]`` on its window band (belt to top)
        and ``top_material[i]`` on its top; lower sides are body."""
        rings = []
        for x, zb, zs, zt, yb, yt in stations:
            zl = zb + 0.35 * (zs - zb)
            ring = [
                (x, -0.97 * yb, zb),
                (x, -yb, zl),
                (x, -0.98 * yb, zs),
                (x, -yt, zt),
                (x, yt, zt),
                (x, 0.98 * yb, zs),
                (x, yb, zl),
                (x, 0.97 * yb, zb),
            ]
            rings.append(self._add_points(ring))
        centre = np.mean([self.points[i] for r in rings for i in r], axis=0)
        for i in range(len(rings) - 1):
            a, b = rings[i], rings[i + 1]
            for k in range(7):
                if k in (2, 4):
                    mat = side_material[i]
                elif k == 3:
                    mat = top_material[i]
                else:
                    mat = BODY
                quad = [a[k], a[k + 1], b[k + 1], b[k]]
                if mat == GLASS:  # a window: a body-coloured frame round inset glass
                    self.face(quad, BODY, outward_from=centre)
                    n = self.normals[-1] if self.faces and self.faces[-1] == quad else None
                    if n is not None:
                        self.inset(quad, n, 0.1, 0.9, 0.12, 0.88, GLASS)
                        if k == 3 and top_reflect:
                            self.inset(quad, n, 0.1, 0.9, 0.12, 0.55, SKY_GLASS, lift=0.008)
                else:
                    self.face(quad, mat, outward_from=centre)
        if front is not None:
            self.face(rings[0], front, outward_from=centre)
        if rear is not None:
            self.face(rings[-1], rear, outward_from=centre)

    def inset(
        self,
        quad: Sequence[int],
        normal: np.ndarray,
        u0: float,
        u1: float,
        v0: float,
        v1: float,
        mat: int,
        *,
        lift: float = 0.004,
    ) -> None:
        """A decal on a quad face ``(a0, a1, b1, b0)``: ``u`` runs a0 -> a1, ``v`` a -> b."""
        a0, a1, b1, b0 = (np.array(self.points[i]) for i in quad)
        off = normal / self.scale * lift  # lift in metres, converted to local units

        def at(u: float, v: float) -> np.ndarray:
            a = a0 + (a1 - a0) * u
            b = b0 + (b1 - b0) * u
            return a + (b - a) * v + off

        pts = [at(u0, v0), at(u1, v0), at(u1, v1), at(u0, v1)]
        self.face(self._add_points(pts), mat, normal=normal, decal=True)

    def box(self, x0, x1, y0, y1, z0, z1, material: int, *, bottom: bool = False) -> None:
        c = [
            (x0, y0, z0),
            (x1, y0, z0),
            (x1, y1, z0),
            (x0, y1, z0),
            (x0, y0, z1),
            (x1, y0, z1),
            (x1, y1, z1),
            (x0, y1, z1),
        ]
        p = self._add_points(c)
        centre = np.mean(c, axis=0)
        quads = [(0, 3, 7, 4), (1, 5, 6, 2), (0, 4, 5, 1), (3, 2, 6, 7), (4, 5, 6, 7)]
        if bottom:
            quads.append((0, 1, 2, 3))
        for q in quads:
            self.face([p[j] for j in q], material, outward_from=centre)

    def front_quad(self, x: float, y0: float, y1: float, z0: float, z1: float, mat: int) -> None:
        """A decal on a plane facing forward (``x`` > 0 side) or backward (``x`` < -0.5)."""
        p = self._add_points([(x, y0, z0), (x, y1, z0), (x, y1, z1), (x, y0, z1)])
        self.face(p, mat, normal=(1.0 if x > -0.5 else -1.0, 0.0, 0.0), decal=True)

    def wheel(self, x: float, y: float, radius_z: float, *, arch: bool = True) -> None:
        """A wheel decal on the side at ``y`` (arch, tyre, hub), radius in units of height."""
        rx = radius_z * self.scale[2] / self.scale[0]
        side = 1.0 if y > 0 else -1.0
        for scale, mat, dy in ((1.18, PLASTIC, 0.002), (1.0, TYRE, 0.004), (0.55, HUB, 0.006)):
            if mat == PLASTIC and not arch:
                continue
            k = MAX_VERTICES
            ang = np.linspace(0, 2 * math.pi, k, endpoint=False)
            pts = [
                (
                    x + scale * rx * math.cos(a),
                    y + side * dy,
                    radius_z + scale * radius_z * math.sin(a),
                )
                for a in ang
            ]
            if mat == PLASTIC:  # the arch is the upper half only
                pts = [p for p in pts if p[2] >= radius_z - 1e-9]
            self.face(self._add_points(pts), mat, normal=(0.0, side, 0.0), decal=True)

    def build(self) -> Mesh:
        points = np.array(self.points, float)
        faces = np.array([f + [f[-1]] * (MAX_VERTICES - len(f)) for f in self.faces], np.int64)
        weights = np.zeros((len(self.faces), len(points)))
        for i, f in enumerate(self.faces):
            weights[i, f] = 1.0 / len(f)
        return Mesh(
            self.kind,
            points,
            faces,
            np.array(self.material, np.int64),
            np.array(self.normals, float),
            np.array(self.decal, bool),
            weights,
        )
