"""The vehicles of one frame: placed, shaded, drawn far to near, and their ground truth measured.

:class:`VehiclePainter` does steps 2-4 of :mod:`signalsight.vision.render`'s frame: each pose's
mesh (:func:`signalsight.vision.render.vehicles.mesh_for`) is placed in the world and projected;
the faces
that face the camera are shaded (ambient + sun, street lamps at night, clear-coat and glass
reflections, haze by distance) and filled far-to-near (painter's algorithm); the shadows and beams
on the road go in first (:class:`~signalsight.vision.render.light.RoadLight`). The same silhouettes
go into an id buffer; its count against each vehicle's un-occluded pixel count gives the
visibility, its per-id bounding rectangle the visible box (:class:`ObjectTruth`).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import cv2
import numpy as np

from signalsight.vision.camera import Camera, project_points
from signalsight.vision.render.background import ASPHALT_RGB, lamp_light
from signalsight.vision.render.conditions import Condition
from signalsight.vision.render.frame import ObjectTruth
from signalsight.vision.render.light import RoadLight
from signalsight.vision.render.mesh import BODY, HEAD, MATERIALS, TAIL, Mesh
from signalsight.vision.render.poses import VehiclePose
from signalsight.vision.render.scene import RoadScene
from signalsight.vision.render.vehicles import mesh_for

__all__ = ["VehiclePainter"]

# per material: albedo (the body colour replaces row BODY) and clear-coat/glass reflectivity
_MATERIAL_RGB = np.array([m[1] or (0, 0, 0) for m in MATERIALS], float)
_MATERIAL_SPEC = np.array([m[2] for m in MATERIALS], float)


def _vehicle_points_world(
    poses: Sequence[VehiclePose], mesh: Mesh
) -> tuple[np.ndarray, np.ndarray]:
    """World points (N, P, 3) of ``mesh`` for every pose and its forward/left unit vectors."""
    arr = np.array(
        [(p.x_m, p.y_m, p.heading_deg, p.length_m, p.width_m, p.height_m) for p in poses]
    )
    hd = np.radians(arr[:, 2])
    fwd = np.stack([np.sin(hd), np.cos(hd)], 1)
    left = np.stack([-np.cos(hd), np.sin(hd)], 1)
    local = mesh.points
    lx = local[None, :, 0] * arr[:, 3:4]
    ly = local[None, :, 1] * arr[:, 4:5]
    z = local[None, :, 2] * arr[:, 5:6]
    x = arr[:, 0:1] + lx * fwd[:, 0:1] + ly * left[:, 0:1]
    y = arr[:, 1:2] + lx * fwd[:, 1:2] + ly * left[:, 1:2]
    return np.stack([x, y, z], -1), np.stack([fwd, left], 1)


@dataclass
class _Drawn:
    """One visible vehicle ready to draw (internal)."""

    index: int
    dist: float
    px: np.ndarray  # (P, 2) int32 quarter pixels
    order: list[int]  # faces to fill, back to front, decals last
    faces: np.ndarray  # (F, MAX_VERTICES) point indices
    colours: list[tuple[float, float, float]]
    lamps: list[tuple[int, bool]]  # (face, is_head) lit lamps facing the camera
    smooth: bool  # anti-aliased edges (vehicles >= 16 px tall; a small one costs less without)
    roi: tuple[int, int, int, int]  # unclipped bounding region in whole pixels, a margin round it


class VehiclePainter:
    """Draws one camera's vehicles into its frames; holds the light and the id buffer.

    Args:
        camera: the camera.
        scene: the static road (its street lamps light the vehicles).
        condition: the light and weather.
        near_m: vehicles with any corner closer than this to the image plane are not drawn.
    """

    def __init__(
        self, camera: Camera, scene: RoadScene, condition: Condition, near_m: float
    ) -> None:
        self.camera = camera
        self.scene = scene
        self.condition = condition
        self.near_m = near_m
        k = camera.intrinsics
        self._shape = (k.height_px, k.width_px)
        self._ids = np.zeros(self._shape, np.uint8)
        c = condition
        sun_az, sun_el = math.radians(c.sun_azimuth_deg), math.radians(c.sun_elevation_deg)
        self._sun = np.array(
            [
                math.sin(sun_az) * math.cos(sun_el),
                math.cos(sun_az) * math.cos(sun_el),
                math.sin(sun_el),
            ]
        )
        self._haze = np.array(c.haze_rgb, float)
        self._sky_glint = np.array(c.sky_horizon_rgb, float)
        self._road_light = RoadLight(camera, condition, self._sun, near_m)

    def _shade(
        self,
        poses: Sequence[VehiclePose],
        mesh: Mesh,
        frames: np.ndarray,
        face_centre: np.ndarray,
        dist_m: np.ndarray,
        centres_xy: np.ndarray,
    ) -> tuple[np.ndarray, np.ndarray]:
        """Shaded BGR colour (N, F, 3) of every face, and which faces face the camera (N, F)."""
        c = self.condition
        fwd, left = frames[:, 0], frames[:, 1]
        nl = mesh.normal  # (F, 3)
        nx = nl[None, :, 0] * fwd[:, None, 0] + nl[None, :, 1] * left[:, None, 0]
        ny = nl[None, :, 0] * fwd[:, None, 1] + nl[None, :, 1] * left[:, None, 1]
        nz = np.broadcast_to(nl[None, :, 2], nx.shape)
        to_cam = self.camera.pose.centre_m[None, None, :] - face_centre
        view = to_cam / np.maximum(np.linalg.norm(to_cam, axis=-1, keepdims=True), 1e-9)
        n_dot_v = nx * view[..., 0] + ny * view[..., 1] + nz * view[..., 2]
        facing = n_dot_v > 0
        n_dot_s = nx * self._sun[0] + ny * self._sun[1] + nz * self._sun[2]
        sun = np.maximum(0.0, n_dot_s)
        lamp = lamp_light(centres_xy, self.scene, c.lamps)[:, None]
        light = c.ambient * (0.62 + 0.38 * nz) + c.sun * sun + lamp * (0.55 + 0.45 * nz)
        mat = mesh.material
        albedo = np.broadcast_to(_MATERIAL_RGB[mat][None], (len(poses), len(mat), 3)).copy()
        body = np.array([p.color_rgb for p in poses], float)
        albedo[:, mat == BODY] = body[:, None, :]
        rgb = albedo * light[..., None]
        # clear coat and glass: the sky mirrored (stronger at grazing angles), a sun highlight
        k_spec = _MATERIAL_SPEC[mat][None, :]
        fresnel = 0.1 + 0.6 * (1.0 - np.clip(n_dot_v, 0.0, 1.0)) ** 3
        sky = np.where(nz[..., None] > -0.2, self._sky_glint, ASPHALT_RGB)
        rgb += (k_spec * fresnel)[..., None] * sky * (c.ambient + c.sun)
        rx = 2 * n_dot_s * nx - self._sun[0]
        ry = 2 * n_dot_s * ny - self._sun[1]
        rz = 2 * n_dot_s * nz - self._sun[2]
        r_dot_v = np.clip(rx * view[..., 0] + ry * view[..., 1] + rz * view[..., 2], 0.0, 1.0)
        rgb += (k_spec * c.sun * 330.0 * r_dot_v**24 * (n_dot_s > 0))[..., None]
        if c.headlights:
            rgb[:, mat == HEAD] = (255.0, 250.0, 236.0)
            rgb[:, mat == TAIL] = (255.0, 42.0, 36.0)
        fog = np.exp(-dist_m / c.visibility_m)[:, None, None]
        rgb = rgb * fog + self._haze * (1 - fog)
        return np.clip(rgb, 0, 255)[..., ::-1], facing

    def _prepare(self, poses: Sequence[VehiclePose]) -> list[_Drawn]:
        """Project every vehicle; keep those in view, far to near, with their faces in order."""
        cam = self.camera
        h, w = self._shape
        groups: dict[int, tuple[Mesh, list[int]]] = {}
        for i, p in enumerate(poses):
            mesh = mesh_for(p.kind, p.vehicle_id)
            groups.setdefault(id(mesh), (mesh, []))[1].append(i)
        drawn: list[_Drawn] = []
        for mesh, idx in groups.values():
            pts, frames = _vehicle_points_world([poses[i] for i in idx], mesh)
            uv, depth = project_points(cam, pts)
            umin, vmin = uv[..., 0].min(1), uv[..., 1].min(1)
            umax, vmax = uv[..., 0].max(1), uv[..., 1].max(1)
            keep = (
                (depth.min(1) > self.near_m) & (umax >= 0) & (umin < w) & (vmax >= 0) & (vmin < h)
            )
            if not keep.any():
                continue
            k = np.flatnonzero(keep)
            sub = [poses[idx[i]] for i in k]
            pts, frames, uv = pts[k], frames[k], uv[k]
            centre = pts.mean(axis=1)
            dist = np.linalg.norm(centre - cam.pose.centre_m, axis=1)
            face_centre = np.matmul(mesh.centre_weights, pts)
            colours, facing = self._shade(sub, mesh, frames, face_centre, dist, centre[:, :2])
            face_depth = np.linalg.norm(face_centre - cam.pose.centre_m, axis=-1)
            px = np.clip(np.round(uv * 4.0), -(1 << 24), 1 << 24).astype(np.int32)  # shift=2
            # projected area of each face (quarter pixels squared), to skip sub-pixel faces
            fp = px[:, mesh.faces].astype(np.float64)  # (N, F, V, 2)
            area = 0.5 * np.abs(
                (fp[..., 0] * np.roll(fp[..., 1], -1, axis=2)).sum(2)
                - (fp[..., 1] * np.roll(fp[..., 0], -1, axis=2)).sum(2)
            )
            height_px = (vmax - vmin)[k]
            lo = (np.floor(px.min(axis=1) / 4.0).astype(int) - 1).tolist()
            hi = (np.floor(px.max(axis=1) / 4.0).astype(int) + 2).tolist()
            draw = facing & (area > 8.0)  # half a pixel
            lit, head = mesh.lit, mesh.head
            for j in range(len(sub)):
                body = np.flatnonzero(draw[j] & ~mesh.decal)
                body = body[np.argsort(-face_depth[j, body], kind="stable")]
                decals = np.flatnonzero(draw[j] & mesh.decal) if height_px[j] >= 10 else body[:0]
                lamps = (
                    [(int(f), bool(head[f])) for f in np.flatnonzero(facing[j] & lit)]
                    if self.condition.headlights
                    else []
                )
                drawn.append(
                    _Drawn(
                        idx[int(k[j])],
                        float(dist[j]),
                        px[j],
                        [*body.tolist(), *decals.tolist()],
                        mesh.faces,
                        colours[j].tolist(),
                        lamps,
                        bool(height_px[j] >= 16),
                        (lo[j][0], lo[j][1], hi[j][0], hi[j][1]),
                    )
                )
        drawn.sort(key=lambda d: -d.dist)
        return drawn

    def draw(
        self, img: np.ndarray, poses: Sequence[VehiclePose]
    ) -> tuple[list[ObjectTruth], list[tuple[int, int, float, bool]] | None]:
        """Draw ``poses`` into ``img``; return their truths (nearest first) and lamp glows."""
        h, w = self._shape
        c = self.condition
        drawn = self._prepare(poses)
        if not drawn:
            return [], None
        sel_poses = [poses[d.index] for d in drawn]
        hd = np.radians([p.heading_deg for p in sel_poses])
        frames = np.stack(
            [np.stack([np.sin(hd), np.cos(hd)], 1), np.stack([-np.cos(hd), np.sin(hd)], 1)], 1
        )
        if c.headlights:
            self._road_light.beams(img, frames, sel_poses, [d.dist for d in drawn])
        self._road_light.contact_shadows(img, sel_poses, frames)
        if c.shadows and c.sun > 0:
            self._road_light.sun_shadows(img, sel_poses, frames)
        ids = self._ids
        ids.fill(0)
        if len(drawn) > 254:
            ids = np.zeros(self._shape, np.uint16)
        glow: list[tuple[int, int, float, bool]] = []
        full: list[tuple[int, tuple[int, int, int, int]]] = []
        rois = []
        in_frame: list[float] = []
        for n, d in enumerate(drawn):
            fid = n + 1
            px = d.px
            line = cv2.LINE_AA if d.smooth else cv2.LINE_8
            for f in d.order:
                cv2.fillConvexPoly(img, px[d.faces[f]], d.colours[f], line, 2)
            hull = cv2.convexHull(px)
            cv2.fillConvexPoly(ids, hull, fid, cv2.LINE_8, 2)
            in_frame.append(_in_frame_fraction(hull, w, h))
            for f, is_head in d.lamps:
                m = px[d.faces[f]].mean(axis=0) / 4.0
                glow.append((int(m[0]), int(m[1]), d.dist, is_head))
            x1, y1, x2, y2 = d.roi  # whole pixels (px is in quarter pixels)
            roi = (min(max(x1, 0), w), min(max(y1, 0), h), min(max(x2, 0), w), min(max(y2, 0), h))
            rois.append(roi)
            # right after drawing, the vehicle's id covers its whole (un-occluded) silhouette
            full.append(_id_pixels(ids, fid, *roi))
        objects: list[ObjectTruth] = []
        for n, d in enumerate(drawn):
            area, full_box = full[n]
            if area == 0:
                continue
            count, box = _id_pixels(ids, n + 1, *rois[n])
            if count == 0:
                continue
            objects.append(
                ObjectTruth(
                    vehicle_id=sel_poses[n].vehicle_id,
                    box_xyxy=box,
                    full_box_xyxy=full_box,
                    visibility=min(1.0, count / area),
                    visible_px=count,
                    distance_m=d.dist,
                    kind=sel_poses[n].kind,
                    in_frame=in_frame[n],
                )
            )
        objects.reverse()  # nearest first
        return objects, glow


def _in_frame_fraction(hull_qpx: np.ndarray, w: int, h: int) -> float:
    """The share of a silhouette (convex hull in quarter pixels) inside the ``w x h`` image."""
    pts = hull_qpx.reshape(-1, 2).astype(np.float32) / 4.0
    total = float(cv2.contourArea(pts))
    if total <= 1e-6:
        return 1.0
    if (
        pts[:, 0].min() >= 0
        and pts[:, 1].min() >= 0
        and pts[:, 0].max() <= w
        and (pts[:, 1].max() <= h)
    ):
        return 1.0
    rect = np.array([[0, 0], [w, 0], [w, h], [0, h]], np.float32)
    inside, _ = cv2.intersectConvexConvex(pts, rect)
    return float(min(1.0, max(0.0, inside / total)))


def _id_pixels(
    ids: np.ndarray, fid: int, x1: int, y1: int, x2: int, y2: int
) -> tuple[int, tuple[int, int, int, int]]:
    """How many pixels of the region hold ``fid``, and their bounding box (xyxy, end exclusive)."""
    if x2 <= x1 or y2 <= y1:
        return 0, (0, 0, 0, 0)
    roi = ids[y1:y2, x1:x2]
    mask = (
        cv2.compare(roi, fid, cv2.CMP_EQ)
        if roi.dtype == np.uint8
        else ((roi == fid).astype(np.uint8) * 255)
    )
    count = int(cv2.countNonZero(mask))
    if count == 0:
        return 0, (0, 0, 0, 0)
    bx, by, bw, bh = cv2.boundingRect(mask)
    return count, (x1 + bx, y1 + by, x1 + bx + bw, y1 + by + bh)
