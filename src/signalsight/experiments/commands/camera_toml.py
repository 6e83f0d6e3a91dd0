"""The TOML of a real-camera service configuration for recorded videos: what ``signalsight render
--camera all`` writes beside its videos (``serve.toml``), so that they can be served as if they
came from cameras at a real junction."""

from __future__ import annotations

from collections.abc import Mapping

from signalsight.control.junction import Junction
from signalsight.vision.count import LaneSectors

__all__ = ["cameras_config_toml"]


def _toml_points(points: tuple[tuple[float, float], ...]) -> str:
    return "[" + ", ".join(f"[{x:.1f}, {y:.1f}]" for x, y in points) + "]"


def cameras_config_toml(
    name: str,
    junction: Junction,
    cameras: list[tuple[str, str, int, int, list[tuple[str, LaneSectors]]]],
    *,
    fixed_greens_s: tuple[float, ...] | None = None,
    controller: str = "smart",
    calibrations: Mapping[str, str] | None = None,
    calibrated: Mapping[str, str] | None = None,
) -> str:
    """A real-camera service configuration (TOML text) for ``cameras``: per camera its name,
    source, width, height and ``(lane id, sectors)`` of each lane it counts. ``signalsight
    render --camera all`` writes one beside its videos, so that they can be served as if they
    came from cameras at a real junction.

    ``calibrations`` (camera name -> its calibration file) and ``calibrated`` (lane id -> its
    lane's name in that calibration) make a camera's lanes take their sectors, queue zone and
    ruler from the calibration; their pixel sectors are then written as comments, for a user
    who wants to count with sectors of their own.

    >>> from signalsight.control.junction import ConflictMatrix, Junction
    >>> from signalsight.vision.count import LaneSectors
    >>> j = Junction.from_link_stages([0, 1], ConflictMatrix.from_pairs(2, [(0, 1)]), 4, 2,
    ...                               link_lanes=("a_0", "b_0"))
    >>> sq = lambda y: ((0, y), (100, y), (100, y + 50), (0, y + 50))
    >>> text = cameras_config_toml("x", j, [("a", "a.mp4", 320, 180, [("a_0",
    ...     LaneSectors("a_0", sq(0), sq(50)))]), ("b", "b.mp4", 320, 180, [("b_0",
    ...     LaneSectors("b_0", sq(0), sq(50)))])])
    >>> import tomllib
    >>> [c["name"] for c in tomllib.loads(text)["cameras"]]
    ['a', 'b']

    ``tests/experiments/commands/test_camera_toml.py`` reads what it writes back through
    ``serve``'s own configuration check.
    """
    calibrations = dict(calibrations or {})
    calibrated = dict(calibrated or {})
    every = bool(cameras) and all(cam in calibrations for cam, *_ in cameras)
    lines = [
        f"# signalsight serve --config {name}.toml: recorded videos served as live cameras",
        f'name = "{name}"',
        "interval_s = 60",
        "",
        "[junction]",
        f'name = "{junction.name}"',
        "stages = [" + ", ".join(f'"{s.green}"' for s in junction.stages) + "]",
        "links = [" + ", ".join(f'"{lane}"' for lane in junction.link_lanes) + "]",
        "conflicts = ["
        + ", ".join(
            f"[{i}, {j}]"
            for i in range(junction.n_links)
            for j in range(i + 1, junction.n_links)
            if junction.conflicts.conflict(i, j)
        )
        + "]",
        "",
        "[timing]",
        f"amber_s = {junction.stages[0].amber_s:g}",
        f"all_red_s = {junction.stages[0].all_red_s:g}",
    ]
    if fixed_greens_s is not None:
        lines.append("fixed_greens_s = [" + ", ".join(f"{g:g}" for g in fixed_greens_s) + "]")
    lines += ["", "[controller]", f'name = "{controller}"']
    if every:
        lines.append(
            "# every camera is calibrated: the controllers that read queues run too "
            "(lookahead, sotl, ...)"
        )
    lines += ["", "[head]", 'kind = "dry-run"']
    lines += ["", "[vision]", 'counter = "robust"']
    for cam, source, w, h, lanes in cameras:
        lines += ["", "[[cameras]]", f'name = "{cam}"', f'source = "{source}"']
        lines += [f"width_px = {w}", f"height_px = {h}"]
        if cam in calibrations:
            lines.append(f'calibration = "{calibrations[cam]}"')
        for lane_id, s in lanes:
            lines += ["", "[[cameras.lanes]]", f'lane = "{lane_id}"']
            pixels = [
                f"sector1 = {_toml_points(s.sector1_px)}",
                f"sector2 = {_toml_points(s.sector2_px)}",
            ]
            if cam in calibrations and lane_id in calibrated:
                lines += [
                    f'calibrated = "{calibrated[lane_id]}"',
                    "# the calibration gives this lane's sectors, queue zone and ruler; to count",
                    "# with pixel polygons of your own instead (the queue view stays calibrated),",
                    "# uncomment and edit these:",
                    *(f"# {p}" for p in pixels),
                ]
            else:
                lines += pixels
            lines.append(f'direction = "{s.direction}"')
    return "\n".join(lines) + "\n"
