"""Vehicle classes and their meshes for the renderer: car, van, truck, bus, motorbike.

Each class is a small polygon mesh built here from a few numbers (no model files): a car is a
*loft*, cross-section rings at stations along its length (nose, hood, windscreen, roof with a
B-pillar, rear window, boot) joined by quads, so the body has rounded shoulders, a raked screen,
side windows between pillars; wheels with hubs, wheel arches, head and tail lamps, grille and
number plates are *decals*, flat polygons a centimetre off the surface they sit on. A van is a
tall loft with a short bonnet, a truck a cab-over cab and a separate cargo box, a bus a long box
with a band of windows, a motorbike a narrow frame, two wheels and a rider.

Points are in units of the pose's length, width and height (``x`` forward with the front bumper
at 0 and the rear at -1, ``y`` to the left in [-0.5, 0.5], ``z`` up in [0, 1]), so a mesh fits any
vehicle size SUMO gives. Every face is a convex polygon padded to :data:`MAX_VERTICES` points
(repeating its last point), with a material and an outward normal computed at the class's
nominal size.

Pixels only: nothing here reads SUMO; :func:`kind_for_vclass` maps SUMO's vehicle classes to ours
for the simulation side.
"""

from __future__ import annotations

import functools
import math
import zlib
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

__all__ = [
    "KIND_SIZES_M",
    "MATERIALS",
    "MAX_VERTICES",
    "VEHICLE_KINDS",
    "Mesh",
    "kind_for_vclass",
    "mesh_for",
]

VEHICLE_KINDS = ("car", "van", "truck", "bus", "motorbike")
# nominal (length, width, height) in metres: Giulia; a Sprinter-size van; a 2-axle box truck;
# a 12 m city bus; a 125 cc motorbike with its rider
KIND_SIZES_M: dict[str, tuple[float, float, float]] = {
    "car": (4.643, 1.87, 1.45),
    "van": (5.3, 2.0, 2.45),
    "truck": (8.5, 2.5, 3.4),
    "bus": (12.0, 2.55, 3.1),
    "motorbike": (2.1, 0.8, 1.45),
}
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
        kind: the class (one of :data:`VEHICLE_KINDS`).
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


class _Builder:
    """Collects points and faces; normals are oriented away from each part's centre."""

    def __init__(self, kind: str) -> None:
        self.kind = kind
        self.scale = np.array(KIND_SIZES_M[kind], float)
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


def _car(hatch: bool) -> Mesh:
    b = _Builder("car")
    B, G = BODY, GLASS
    if hatch:  # a hatchback: the roof runs further back and the tail is near-vertical
        stations = [
            (0.000, 0.15, 0.42, 0.46, 0.46, 0.40),
            (-0.035, 0.12, 0.50, 0.54, 0.50, 0.43),
            (-0.30, 0.12, 0.60, 0.63, 0.50, 0.44),
            (-0.50, 0.12, 0.64, 1.00, 0.50, 0.39),
            (-0.63, 0.12, 0.65, 1.00, 0.50, 0.39),
            (-0.65, 0.12, 0.65, 1.00, 0.50, 0.39),
            (-0.88, 0.12, 0.65, 0.98, 0.50, 0.38),
            (-0.985, 0.14, 0.62, 0.80, 0.49, 0.40),
            (-1.000, 0.16, 0.58, 0.62, 0.47, 0.41),
        ]
        side = [B, B, B, G, B, G, B, B]
        top = [B, B, G, B, B, B, G, B]
    else:
        stations = [
            (0.000, 0.15, 0.42, 0.46, 0.46, 0.40),
            (-0.035, 0.12, 0.50, 0.54, 0.50, 0.43),
            (-0.30, 0.12, 0.60, 0.63, 0.50, 0.44),
            (-0.47, 0.12, 0.64, 1.00, 0.50, 0.39),
            (-0.60, 0.12, 0.65, 1.00, 0.50, 0.39),
            (-0.62, 0.12, 0.65, 1.00, 0.50, 0.39),
            (-0.76, 0.12, 0.65, 0.97, 0.50, 0.38),
            (-0.90, 0.12, 0.64, 0.68, 0.50, 0.42),
            (-1.000, 0.16, 0.60, 0.63, 0.48, 0.41),
        ]
        side = [B, B, B, G, B, G, B, B]
        top = [B, B, G, B, B, B, G, B]
    b.box(-0.92, -0.08, -0.45, 0.45, 0.0, 0.14, PLASTIC)  # underbody: dark gap above the road
    b.loft(stations, side, top)
    for y0, y1 in ((-0.58, -0.49), (0.49, 0.58)):
        b.box(-0.33, -0.30, y0, y1, 0.60, 0.67, BODY)  # door mirrors
    for y in (-0.505, 0.505):
        for x in (-0.17, -0.80):
            b.wheel(x, y, 0.22)
    f = 0.003
    b.front_quad(f, -0.20, 0.20, 0.24, 0.36, PLASTIC)  # grille
    b.front_quad(f, -0.44, -0.27, 0.33, 0.41, HEAD)
    b.front_quad(f, 0.27, 0.44, 0.33, 0.41, HEAD)
    b.front_quad(f, -0.12, 0.12, 0.17, 0.24, PLATE)
    b.front_quad(f, -0.40, 0.40, 0.15, 0.17, PLASTIC)  # bumper lip
    r = -1.0 - f
    b.front_quad(r, -0.46, -0.30, 0.44, 0.54, TAIL)
    b.front_quad(r, 0.30, 0.46, 0.44, 0.54, TAIL)
    b.front_quad(r, -0.12, 0.12, 0.28, 0.36, PLATE)
    return b.build()


def _van() -> Mesh:
    b = _Builder("van")
    B, G = BODY, GLASS
    stations = [
        (0.000, 0.14, 0.34, 0.37, 0.47, 0.42),
        (-0.03, 0.11, 0.40, 0.43, 0.50, 0.45),
        (-0.13, 0.11, 0.44, 0.47, 0.50, 0.46),
        (-0.25, 0.11, 0.46, 0.97, 0.50, 0.46),
        (-0.38, 0.11, 0.46, 1.00, 0.50, 0.47),
        (-0.40, 0.11, 0.46, 1.00, 0.50, 0.47),
        (-1.000, 0.13, 0.46, 1.00, 0.50, 0.47),
    ]
    b.box(-0.94, -0.06, -0.45, 0.45, 0.0, 0.12, PLASTIC)
    b.loft(stations, [B, B, B, G, B, B], [B, B, G, B, B, B])
    for y0, y1 in ((-0.57, -0.49), (0.49, 0.57)):
        b.box(-0.22, -0.20, y0, y1, 0.50, 0.60, PLASTIC)
    for y in (-0.505, 0.505):
        for x in (-0.13, -0.82):
            b.wheel(x, y, 0.14)
    f = 0.003
    b.front_quad(f, -0.22, 0.22, 0.18, 0.29, PLASTIC)
    b.front_quad(f, -0.44, -0.28, 0.25, 0.32, HEAD)
    b.front_quad(f, 0.28, 0.44, 0.25, 0.32, HEAD)
    b.front_quad(f, -0.11, 0.11, 0.13, 0.18, PLATE)
    r = -1.0 - f
    b.front_quad(r, -0.40, -0.04, 0.62, 0.85, GLASS)  # rear door windows
    b.front_quad(r, 0.04, 0.40, 0.62, 0.85, GLASS)
    b.front_quad(r, -0.48, -0.40, 0.22, 0.40, TAIL)
    b.front_quad(r, 0.40, 0.48, 0.22, 0.40, TAIL)
    b.front_quad(r, -0.11, 0.11, 0.14, 0.19, PLATE)
    return b.build()


def _truck() -> Mesh:
    b = _Builder("truck")
    B, G = BODY, GLASS
    cab = [
        (0.000, 0.12, 0.38, 0.80, 0.48, 0.45),
        (-0.015, 0.10, 0.40, 0.82, 0.50, 0.47),
        (-0.20, 0.10, 0.40, 0.82, 0.50, 0.47),
        (-0.26, 0.10, 0.40, 0.80, 0.50, 0.47),
    ]
    b.loft(cab, [B, G, B], [B, B, B])
    b.box(-1.0, -0.28, -0.5, 0.5, 0.30, 1.0, CARGO)
    b.box(-0.97, -0.02, -0.42, 0.42, 0.02, 0.30, PLASTIC)  # chassis and the gap under the box
    for y in (-0.505, 0.505):
        for x in (-0.10, -0.70, -0.82):
            b.wheel(x, y, 0.15, arch=False)
    f = 0.003
    b.front_quad(f, -0.44, 0.44, 0.45, 0.76, GLASS)  # cab-over windscreen
    b.front_quad(f, -0.30, 0.30, 0.20, 0.36, PLASTIC)
    b.front_quad(f, -0.46, -0.34, 0.16, 0.22, HEAD)
    b.front_quad(f, 0.34, 0.46, 0.16, 0.22, HEAD)
    b.front_quad(f, -0.09, 0.09, 0.10, 0.14, PLATE)
    r = -1.0 - f
    b.front_quad(r, -0.48, -0.38, 0.12, 0.20, TAIL)
    b.front_quad(r, 0.38, 0.48, 0.12, 0.20, TAIL)
    return b.build()


def _bus() -> Mesh:
    b = _Builder("bus")
    B, G = BODY, GLASS
    stations = [
        (0.000, 0.10, 0.30, 0.96, 0.48, 0.46),
        (-0.01, 0.09, 0.32, 1.00, 0.50, 0.48),
        (-0.12, 0.09, 0.32, 1.00, 0.50, 0.48),
        (-0.14, 0.09, 0.32, 1.00, 0.50, 0.48),
        (-0.40, 0.09, 0.32, 1.00, 0.50, 0.48),
        (-0.42, 0.09, 0.32, 1.00, 0.50, 0.48),
        (-0.70, 0.09, 0.32, 1.00, 0.50, 0.48),
        (-0.72, 0.09, 0.32, 1.00, 0.50, 0.48),
        (-0.99, 0.09, 0.32, 1.00, 0.50, 0.48),
        (-1.000, 0.10, 0.30, 0.96, 0.48, 0.46),
    ]
    b.box(-0.95, -0.05, -0.45, 0.45, 0.0, 0.10, PLASTIC)
    b.loft(stations, [B, G, B, G, B, G, B, G, B], [B] * 9)
    for y in (-0.505, 0.505):
        for x in (-0.17, -0.78):
            b.wheel(x, y, 0.16)
    f = 0.003
    b.front_quad(f, -0.45, 0.45, 0.36, 0.84, GLASS)
    b.front_quad(f, -0.36, 0.36, 0.86, 0.93, PLASTIC)  # destination sign
    b.front_quad(f, -0.46, -0.32, 0.14, 0.20, HEAD)
    b.front_quad(f, 0.32, 0.46, 0.14, 0.20, HEAD)
    b.front_quad(f, -0.10, 0.10, 0.10, 0.15, PLATE)
    r = -1.0 - f
    b.front_quad(r, -0.40, 0.40, 0.62, 0.88, GLASS)
    b.front_quad(r, -0.48, -0.38, 0.20, 0.32, TAIL)
    b.front_quad(r, 0.38, 0.48, 0.20, 0.32, TAIL)
    return b.build()


def _motorbike() -> Mesh:
    b = _Builder("motorbike")
    rz = 0.21  # 0.3 m wheels
    for x in (-0.15, -0.85):
        b.box(x - 0.13, x + 0.13, -0.07, 0.07, 0.0, 2 * rz, TYRE)
    b.box(-0.80, -0.20, -0.16, 0.16, 0.26, 0.50, BODY)  # tank, engine, seat
    b.box(-0.30, -0.22, -0.50, 0.50, 0.58, 0.61, PLASTIC)  # handlebar
    b.box(-0.62, -0.40, -0.26, 0.26, 0.50, 0.86, CLOTHES)  # rider's torso
    b.box(-0.56, -0.42, -0.15, 0.15, 0.86, 1.00, BODY)  # helmet
    b.box(-0.72, -0.45, -0.22, 0.22, 0.30, 0.50, CLOTHES)  # legs
    for y in (-0.075, 0.075):
        b.wheel(-0.15, y, rz, arch=False)
        b.wheel(-0.85, y, rz, arch=False)
    b.front_quad(0.0, -0.08, 0.08, 0.44, 0.52, HEAD)
    b.front_quad(-1.0, -0.08, 0.08, 0.40, 0.46, TAIL)
    return b.build()


_MESHES: dict[str, tuple[Mesh, ...]] = {}


def mesh_for(kind: str, vehicle_id: str = "") -> Mesh:
    """The mesh of ``kind`` (cars: a saloon or a hatchback, by a hash of ``vehicle_id``).

    >>> mesh_for("car", "a").kind, mesh_for("bus").faces.shape[1]
    ('car', 10)
    """
    if not _MESHES:
        _MESHES.update(
            car=(_car(False), _car(True)),
            van=(_van(),),
            truck=(_truck(),),
            bus=(_bus(),),
            motorbike=(_motorbike(),),
        )
    try:
        variants = _MESHES[kind]
    except KeyError:
        raise ValueError(
            f"vehicle kind must be one of {', '.join(VEHICLE_KINDS)}, got {kind!r}"
        ) from None
    if len(variants) == 1:
        return variants[0]
    return variants[zlib.crc32(vehicle_id.encode()) % len(variants)]


def kind_for_vclass(vclass: str, type_id: str = "") -> str:
    """Our vehicle kind for a SUMO vehicle class (and its type id, for hints such as ``van``).

    >>> [kind_for_vclass(c) for c in ("passenger", "delivery", "truck", "bus", "motorcycle")]
    ['car', 'van', 'truck', 'bus', 'motorbike']
    >>> kind_for_vclass("passenger", "van_type"), kind_for_vclass("unknown")
    ('van', 'car')
    """
    v = vclass.lower()
    t = type_id.lower()
    for kind in VEHICLE_KINDS:
        if kind in t:
            return kind
    if v == "delivery":
        return "van"
    if v in ("truck", "trailer", "semitrailer", "emergency", "army"):
        return "truck"
    if v in ("bus", "coach", "tram"):
        return "bus"
    if v in ("motorcycle", "moped"):
        return "motorbike"
    return "car"
