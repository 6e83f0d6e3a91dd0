"""The vehicle classes the renderer draws: car, van, truck, bus, motorbike — kinds, sizes, meshes.

This module holds :data:`VEHICLE_KINDS`, their nominal sizes (:data:`KIND_SIZES_M`), the numbers
of each class's mesh, :func:`mesh_for` (the mesh of a kind, built once) and
:func:`kind_for_vclass` (SUMO's vehicle classes to ours). The mesh type, its materials and the
builder (loft, boxes, wheels, windows, decals) are in :mod:`signalsight.vision.render.mesh`; their
names
are re-exported here.

A car is a *loft*, cross-section rings at stations along its length (nose, hood, windscreen, roof
with a B-pillar, rear window, boot) joined by quads, so the body has rounded shoulders, a raked
screen, side windows between pillars; wheels with hubs, wheel arches, head and tail lamps, grille
and number plates are *decals*, flat polygons a centimetre off the surface they sit on. A van
is a tall loft with a short bonnet, a truck a cab-over cab and a separate cargo box, a bus a long
box with a band of windows, a motorbike a narrow frame, two wheels and a rider.

Points are in units of the pose's length, width and height (``x`` forward with the front bumper
at 0 and the rear at -1, ``y`` to the left in [-0.5, 0.5], ``z`` up in [0, 1]), so a mesh fits any
vehicle size SUMO gives.

Pixels only: nothing here reads SUMO; :func:`kind_for_vclass` maps SUMO's vehicle classes to ours
for the simulation side.
"""

from __future__ import annotations

import zlib

from signalsight.vision.render.mesh import (
    BODY,
    CARGO,
    CLOTHES,
    GLASS,
    HEAD,
    HUB,
    MATERIALS,
    MAX_VERTICES,
    PLASTIC,
    PLATE,
    SKY_GLASS,
    TAIL,
    TYRE,
    Mesh,
    MeshBuilder,
)

__all__ = [
    "BODY",
    "CARGO",
    "CLOTHES",
    "GLASS",
    "HEAD",
    "HUB",
    "KIND_SIZES_M",
    "MATERIALS",
    "MAX_VERTICES",
    "PLASTIC",
    "PLATE",
    "SKY_GLASS",
    "TAIL",
    "TYRE",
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


def _builder(kind: str) -> MeshBuilder:
    return MeshBuilder(kind, KIND_SIZES_M[kind])


def _car(hatch: bool) -> Mesh:
    b = _builder("car")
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
    b = _builder("van")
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
    b = _builder("truck")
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
    b = _builder("bus")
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
    b = _builder("motorbike")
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
