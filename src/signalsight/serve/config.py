"""What ``signalsight serve --config intersection.toml`` reads, checked before anything starts.

Two kinds of site, one file format (see ``examples/serve/*.toml``):

* **simulated** — a ``[sumo]`` table: the paper's rings (``rings = "80/20"``) or a SUMO net with
  routes and a traffic light id. The cameras are the synthetic cameras of the running simulation
  (pixels only), the signal head is the SUMO junction;
* **real cameras** — a ``[junction]`` table (its stages as per-link strings, or a SUMO net + tls id
  to read them from) and one ``[[cameras]]`` table per approach camera: its source (a video file,
  an ``rtsp://`` / ``http://`` stream or a camera index), its image size and the sectors of each
  lane it counts. The signal head is the dry-run head (:mod:`signalsight.control.heads`).

Every error names the table and key and says what was expected and what came.
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from signalsight.control.junction import ConflictMatrix, Junction, Stage
from signalsight.control.timing import TimingRules
from signalsight.vision.count import LaneSectors, lane_sectors_from_mapping

__all__ = [
    "HEADS",
    "CameraConfig",
    "ServeConfig",
    "SumoSite",
    "demo_config",
    "load_config",
]

HEADS = ("sumo", "dry-run")
_TOP_KEYS = {
    "name",
    "interval_s",
    "step_s",
    "sumo",
    "junction",
    "timing",
    "controller",
    "head",
    "vision",
    "cameras",
}


@dataclass(frozen=True)
class SumoSite:
    """A simulated intersection: the paper's rings (``rings``: a group label) or a net."""

    rings: str | None = None
    net: Path | None = None
    routes: tuple[Path, ...] = ()
    tls: str | None = None
    end_s: float = 3 * 3600.0
    seed: int = 0


@dataclass(frozen=True)
class CameraConfig:
    """One approach camera of a real junction."""

    name: str
    source: str
    width_px: int
    height_px: int
    lanes: tuple[LaneSectors, ...]
    lane_ids: tuple[str, ...]  # the junction lane each of ``lanes`` counts


@dataclass(frozen=True)
class ServeConfig:
    """A checked service configuration."""

    name: str
    sumo: SumoSite | None = None
    junction: Junction | None = None
    rules: TimingRules = field(default_factory=TimingRules)
    fixed_greens_s: tuple[float, ...] | None = None
    controller: str = "smart"
    controller_options: tuple[tuple[str, object], ...] = ()
    qmax_veh_h: float = 1679.0
    head: str = "sumo"
    vision: dict[str, Any] = field(default_factory=dict)
    cameras: tuple[CameraConfig, ...] = ()
    interval_s: float = 60.0
    step_s: float = 0.2
    source: str = ""

    @property
    def simulated(self) -> bool:
        return self.sumo is not None


class ConfigError(ValueError):
    """A configuration that cannot run (one line: where, what was expected, what came)."""


def _where(path: str | Path, key: str) -> str:
    return f"{path}: {key}"


def _number(where: str, value: Any, *, low: float = 0.0, strict: bool = True) -> float:
    ok = not isinstance(value, bool) and isinstance(value, (int, float)) and math.isfinite(value)
    if not ok or (value <= low if strict else value < low):
        sign = ">" if strict else ">="
        raise ConfigError(f"{where}: expected a number {sign} {low:g}, got {value!r}")
    return float(value)


def _table(where: str, value: Any) -> dict[str, Any]:
    if not isinstance(value, dict):
        raise ConfigError(f"{where}: expected a table, got {value!r}")
    return value


def _unknown(where: str, table: dict[str, Any], allowed: set[str]) -> None:
    extra = sorted(set(table) - allowed)
    if extra:
        raise ConfigError(f"{where}: unknown key(s) {extra}; expected some of {sorted(allowed)}")


def _rel(base: Path, value: Any, where: str) -> Path:
    if not isinstance(value, str) or not value:
        raise ConfigError(f"{where}: expected a file path, got {value!r}")
    p = Path(value)
    return p if p.is_absolute() else base / p


def _rules(where: str, timing: dict[str, Any], n_stages: int) -> TimingRules:
    allowed = {"amber_s", "all_red_s", "min_green_s", "max_green_s", "max_cycle_s"}
    kwargs = {
        k: _number(f"{where}.{k}", v, strict=k != "all_red_s")
        for k, v in timing.items()
        if k in allowed
    }
    try:
        return TimingRules(n_phases=n_stages, **kwargs)
    except ValueError as exc:
        raise ConfigError(f"{where}: {exc}") from None


def _explicit_junction(
    where: str, table: dict[str, Any], amber_s: float, all_red_s: float
) -> Junction:
    stages = table.get("stages")
    if (
        not isinstance(stages, list)
        or len(stages) < 2
        or not all(isinstance(s, str) for s in stages)
    ):
        raise ConfigError(
            f"{where}.stages: expected two or more per-link green strings like ['GGrr', 'rrGG'], "
            f"got {stages!r}"
        )
    n = len(stages[0])
    links = table.get("links")
    if (
        not isinstance(links, list)
        or len(links) != n
        or not all(isinstance(x, str) and x for x in links)
    ):
        raise ConfigError(
            f"{where}.links: expected {n} approach lane ids (one per link), got {links!r}"
        )
    if "conflicts" in table:
        pairs = table["conflicts"]
        if not isinstance(pairs, list) or not all(
            isinstance(p, list) and len(p) == 2 and all(isinstance(i, int) for i in p)
            for p in pairs
        ):
            raise ConfigError(
                f"{where}.conflicts: expected link pairs like [[0, 2], [1, 3]], got {pairs!r}"
            )
        pair_list = [(int(a), int(b)) for a, b in pairs]
    else:  # links never green together conflict
        pair_list = [
            (i, j)
            for i in range(n)
            for j in range(i + 1, n)
            if not any(s[i] in "Gg" and s[j] in "Gg" for s in stages if len(s) == n)
        ]
    try:
        conflicts = ConflictMatrix.from_pairs(n, pair_list)
        return Junction(
            tuple(
                Stage(g, amber_s, all_red_s, name=chr(ord("A") + k)) for k, g in enumerate(stages)
            ),
            conflicts,
            tuple(links),
            name=str(table.get("name", "")),
        )
    except ValueError as exc:
        raise ConfigError(f"{where}: {exc}") from None


def _camera(base: Path, where: str, item: Any, lanes: set[str]) -> CameraConfig:
    item = _table(where, item)
    _unknown(where, item, {"name", "source", "width_px", "height_px", "lanes"})
    name = item.get("name")
    if not isinstance(name, str) or not name.isidentifier():
        raise ConfigError(f"{where}.name: expected a camera name like 'north', got {name!r}")
    if "source" not in item:
        raise ConfigError(
            f"{where}: camera {name!r} has no source (a video file, a stream URL or a camera index)"
        )
    source = item["source"]
    if isinstance(source, int) and not isinstance(source, bool):
        source = str(source)
    if not isinstance(source, str) or not source:
        raise ConfigError(
            f"{where}.source: expected a video file, stream URL or camera index, got {source!r}"
        )
    from signalsight.vision.stream import is_stream

    if not is_stream(source):
        source = str(_rel(base, source, f"{where}.source"))
    size = []
    for key in ("width_px", "height_px"):
        v = item.get(key)
        if isinstance(v, bool) or not isinstance(v, int) or v < 32:
            raise ConfigError(
                f"{where}.{key}: expected the camera's image size in pixels (>= 32), got {v!r}"
            )
        size.append(v)
    raw = item.get("lanes")
    if not isinstance(raw, list) or not raw:
        raise ConfigError(
            f"{where}.lanes: camera {name!r} counts no lane; expected [[cameras.lanes]] tables"
        )
    sectors, ids = [], []
    for k, lane in enumerate(raw):
        lw = f"{where}.lanes[{k}]"
        lane = _table(lw, lane)
        lane_id = lane.get("lane")
        if not isinstance(lane_id, str) or (lanes and lane_id not in lanes):
            raise ConfigError(
                f"{lw}.lane: expected one of the junction's lanes {sorted(lanes)}, got {lane_id!r}"
            )
        spec = {k2: v for k2, v in lane.items() if k2 != "lane"}
        spec.setdefault("name", lane_id)
        try:
            s = lane_sectors_from_mapping(spec, lane_id)
        except ValueError as exc:
            raise ConfigError(f"{lw}: {exc}") from None
        for label, poly in (("sector1", s.sector1_px), ("sector2", s.sector2_px)):
            outside = [p for p in poly if not (0 <= p[0] <= size[0] and 0 <= p[1] <= size[1])]
            if outside:
                raise ConfigError(
                    f"{lw}.{label}: point {outside[0]} lies outside the {size[0]}x{size[1]} image"
                )
        sectors.append(s)
        ids.append(lane_id)
    _check_overlaps(where, sectors)
    return CameraConfig(name, source, size[0], size[1], tuple(sectors), tuple(ids))


def _check_overlaps(where: str, sectors: list[LaneSectors]) -> None:
    """Two lanes of one camera whose sectors overlap would count one vehicle twice."""
    from matplotlib.path import Path as PolygonPath

    for i, a in enumerate(sectors):
        for b in sectors[i + 1 :]:
            for pa in (a.sector1_px, a.sector2_px):
                for pb in (b.sector1_px, b.sector2_px):
                    if _overlap(PolygonPath(pa), PolygonPath(pb), pa, pb):
                        raise ConfigError(
                            f"{where}: lanes {a.name!r} and {b.name!r} have overlapping sectors "
                            "(a vehicle in both would be counted twice)"
                        )


def _overlap(pa: Any, pb: Any, a: tuple, b: tuple) -> bool:
    # shrink each polygon a little towards its centre so that a shared border is no overlap
    import numpy as np

    def shrunk(poly: tuple) -> Any:
        arr = np.asarray(poly, dtype=float)
        c = arr.mean(axis=0)
        return c + (arr - c) * 0.98

    from matplotlib.path import Path as PolygonPath

    sa, sb = shrunk(a), shrunk(b)
    return bool(
        PolygonPath(sa).contains_points(sb).any()
        or PolygonPath(sb).contains_points(sa).any()
        or PolygonPath(sa).intersects_path(PolygonPath(sb), filled=True)
    )


def load_config(path: str | Path) -> ServeConfig:
    """Read and check a service configuration (TOML).

    Raises:
        ConfigError: anything that would not run, in one line.
    """
    path = Path(path)
    if not path.is_file():
        raise ConfigError(f"--config: expected a TOML file, got {str(path)!r} (not found)")
    try:
        data = tomllib.loads(path.read_text(encoding="utf-8"))
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise ConfigError(f"{path}: not valid TOML: {exc}") from None
    return config_from_mapping(data, base=path.parent, source=str(path))


def config_from_mapping(
    data: dict[str, Any], *, base: Path, source: str = "<config>"
) -> ServeConfig:
    """:func:`load_config` on a parsed mapping (``base``: where relative paths start)."""
    _unknown(source, data, _TOP_KEYS)
    name = str(data.get("name", Path(source).stem))
    interval_s = _number(_where(source, "interval_s"), data.get("interval_s", 60.0))
    step_s = _number(_where(source, "step_s"), data.get("step_s", 0.2))
    if step_s > 1.0:
        raise ConfigError(f"{source}: step_s: expected at most 1 s, got {step_s}")
    timing = _table(_where(source, "[timing]"), data.get("timing", {}))
    _unknown(
        f"{source}: [timing]",
        timing,
        {"amber_s", "all_red_s", "min_green_s", "max_green_s", "max_cycle_s", "fixed_greens_s"},
    )
    ctrl = _table(_where(source, "[controller]"), data.get("controller", {}))
    _unknown(f"{source}: [controller]", ctrl, {"name", "options", "qmax_veh_h"})
    controller = ctrl.get("name", "smart")
    options = _table(_where(source, "[controller].options"), ctrl.get("options", {}))
    qmax = _number(_where(source, "[controller].qmax_veh_h"), ctrl.get("qmax_veh_h", 1679.0))
    _check_controller(source, controller, options)
    vision = _table(_where(source, "[vision]"), data.get("vision", {}))
    _unknown(
        f"{source}: [vision]",
        vision,
        {"backend", "tracker", "counter", "fps", "condition", "backend_options"},
    )
    head_table = _table(_where(source, "[head]"), data.get("head", {}))
    sumo_table = data.get("sumo")
    head = head_table.get("kind", "sumo" if sumo_table is not None else "dry-run")
    if head not in HEADS:
        raise ConfigError(
            f"{source}: [head].kind: expected one of {', '.join(HEADS)}, got {head!r}"
        )
    greens = timing.get("fixed_greens_s")
    fixed = None
    if greens is not None:
        if not isinstance(greens, list):
            raise ConfigError(
                f"{source}: [timing].fixed_greens_s: expected a list of seconds, got {greens!r}"
            )
        fixed = tuple(_number(f"{source}: [timing].fixed_greens_s", g) for g in greens)
    common = dict(
        name=name,
        controller=controller,
        controller_options=tuple(options.items()),
        qmax_veh_h=qmax,
        head=head,
        vision=dict(vision),
        interval_s=interval_s,
        step_s=step_s,
        source=source,
        fixed_greens_s=fixed,
    )
    if sumo_table is not None:
        if head != "sumo":
            raise ConfigError(
                f"{source}: [head].kind: a [sumo] site is driven through SUMO; expected 'sumo', "
                f"got {head!r}"
            )
        if data.get("cameras"):
            raise ConfigError(
                f"{source}: [[cameras]]: a [sumo] site films itself with synthetic cameras; "
                "remove the camera tables"
            )
        site = _sumo_site(base, f"{source}: [sumo]", _table(f"{source}: [sumo]", sumo_table))
        rules = _rules(f"{source}: [timing]", timing, 2)
        return ServeConfig(sumo=site, rules=rules, **common)
    if head == "sumo":
        raise ConfigError(
            f"{source}: [head].kind 'sumo' needs a [sumo] site; real cameras use 'dry-run'"
        )
    jt = data.get("junction")
    if jt is None:
        raise ConfigError(f"{source}: expected a [sumo] site or a [junction] table, got neither")
    jt = _table(f"{source}: [junction]", jt)
    _unknown(f"{source}: [junction]", jt, {"name", "stages", "links", "conflicts", "net", "tls"})
    amber = _number(f"{source}: [timing].amber_s", timing.get("amber_s", 4.0))
    all_red = _number(f"{source}: [timing].all_red_s", timing.get("all_red_s", 2.0), strict=False)
    if "net" in jt:
        from signalsight.sim.junction import read_junction

        try:
            junction = read_junction(
                _rel(base, jt["net"], f"{source}: [junction].net"),
                jt.get("tls"),
                min_amber_s=amber,
                min_all_red_s=all_red,
            )
        except ValueError as exc:
            raise ConfigError(f"{source}: [junction]: {exc}") from None
    else:
        junction = _explicit_junction(f"{source}: [junction]", jt, amber, all_red)
    rules = _rules(f"{source}: [timing]", timing, junction.n_stages)
    if fixed is not None and len(fixed) != junction.n_stages:
        raise ConfigError(
            f"{source}: [timing].fixed_greens_s: expected {junction.n_stages} greens (one per "
            f"stage), got {len(fixed)}"
        )
    cams = data.get("cameras")
    if not isinstance(cams, list) or not cams:
        raise ConfigError(
            f"{source}: [[cameras]]: expected one camera table per approach, got none"
        )
    lanes = set(junction.lanes) - {""}
    cameras = tuple(_camera(base, f"{source}: cameras[{k}]", c, lanes) for k, c in enumerate(cams))
    names = [c.name for c in cameras]
    if len(set(names)) != len(names):
        raise ConfigError(f"{source}: [[cameras]]: camera names must differ, got {names}")
    counted = [lane for c in cameras for lane in c.lane_ids]
    dup = sorted({lane for lane in counted if counted.count(lane) > 1})
    if dup:
        raise ConfigError(
            f"{source}: lane(s) {dup} counted by two cameras (each would count its vehicles)"
        )
    missing = sorted(lanes - set(counted))
    if missing:
        raise ConfigError(
            f"{source}: [[cameras]]: no camera counts approach lane(s) {missing}; every "
            "approach needs a camera"
        )
    return ServeConfig(junction=junction, rules=rules, cameras=cameras, **common)


def _check_controller(source: str, name: Any, options: dict[str, Any]) -> None:
    from signalsight.sim.controllers import controller_names, get_controller

    if not isinstance(name, str) or name not in controller_names():
        raise ConfigError(
            f"{source}: [controller].name: expected one of {', '.join(live_controllers())}, "
            f"got {name!r}"
        )
    spec = get_controller(name)
    if spec.sumo_logic is not None:
        raise ConfigError(
            f"{source}: [controller].name: {name!r} is SUMO's own logic, which the service cannot "
            f"run or switch live; expected one of {', '.join(live_controllers())}"
        )
    try:
        spec.check_options(options)
    except ValueError as exc:
        raise ConfigError(f"{source}: [controller].options: {exc}") from None


def live_controllers() -> tuple[str, ...]:
    """The controllers the service can run and switch between (ours, not SUMO's logics)."""
    from signalsight.sim.controllers import controller_names, get_controller

    return tuple(n for n in controller_names() if get_controller(n).sumo_logic is None)


def _sumo_site(base: Path, where: str, t: dict[str, Any]) -> SumoSite:
    _unknown(where, t, {"rings", "net", "routes", "tls", "end_s", "seed"})
    end_s = _number(f"{where}.end_s", t.get("end_s", 3 * 3600.0))
    seed = t.get("seed", 0)
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise ConfigError(f"{where}.seed: expected an integer >= 0, got {seed!r}")
    if "rings" in t:
        from signalsight.experiments.paper import find_group

        try:
            find_group(str(t["rings"]))
        except ValueError as exc:
            raise ConfigError(f"{where}.rings: {exc}") from None
        return SumoSite(rings=str(t["rings"]), end_s=end_s, seed=seed)
    if "net" not in t:
        raise ConfigError(f"{where}: expected rings = '<paper group>' or net = '<file.net.xml>'")
    net = _rel(base, t["net"], f"{where}.net")
    if not net.is_file():
        raise ConfigError(f"{where}.net: {net} not found")
    routes = t.get("routes", [])
    if not isinstance(routes, list):
        raise ConfigError(f"{where}.routes: expected a list of route files, got {routes!r}")
    paths = tuple(_rel(base, r, f"{where}.routes") for r in routes)
    for p in paths:
        if not p.is_file():
            raise ConfigError(f"{where}.routes: {p} not found")
    return SumoSite(net=net, routes=paths, tls=t.get("tls"), end_s=end_s, seed=seed)


def demo_config(
    *, group: str = "80/20", end_s: float = 3 * 3600.0, interval_s: float = 60.0
) -> ServeConfig:
    """``serve --demo``: the paper's rings (group ``80/20``) with the synthetic cameras, the
    vision sensor and the paper's smart controller."""
    return ServeConfig(
        name=f"paper rings {group}",
        sumo=SumoSite(rings=group, end_s=end_s),
        controller="smart",
        head="sumo",
        vision={"counter": "robust"},
        interval_s=interval_s,
        source="--demo",
    )


def _toml_points(points: tuple[tuple[float, float], ...]) -> str:
    return "[" + ", ".join(f"[{x:.1f}, {y:.1f}]" for x, y in points) + "]"


def cameras_config_toml(
    name: str,
    junction: Junction,
    cameras: list[tuple[str, str, int, int, list[tuple[str, LaneSectors]]]],
    *,
    fixed_greens_s: tuple[float, ...] | None = None,
    controller: str = "smart",
) -> str:
    """A real-camera service configuration (TOML text) for ``cameras``: per camera its name,
    source, width, height and ``(lane id, sectors)`` of each lane it counts. ``signalsight
    render --camera all`` writes one beside its videos, so that they can be served as if they
    came from cameras at a real junction.

    >>> from signalsight.control.junction import ConflictMatrix, Junction
    >>> from signalsight.vision.count import LaneSectors
    >>> j = Junction.from_link_stages([0, 1], ConflictMatrix.from_pairs(2, [(0, 1)]), 4, 2,
    ...                               link_lanes=("a_0", "b_0"))
    >>> sq = lambda y: ((0, y), (100, y), (100, y + 50), (0, y + 50))
    >>> text = cameras_config_toml("x", j, [("a", "a.mp4", 320, 180, [("a_0",
    ...     LaneSectors("a_0", sq(0), sq(50)))]), ("b", "b.mp4", 320, 180, [("b_0",
    ...     LaneSectors("b_0", sq(0), sq(50)))])])
    >>> config_from_mapping(tomllib.loads(text), base=Path(".")).junction.lanes
    ('a_0', 'b_0')
    """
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
    lines += ["", "[controller]", f'name = "{controller}"', "", "[head]", 'kind = "dry-run"']
    lines += ["", "[vision]", 'counter = "robust"']
    for cam, source, w, h, lanes in cameras:
        lines += ["", "[[cameras]]", f'name = "{cam}"', f'source = "{source}"']
        lines += [f"width_px = {w}", f"height_px = {h}"]
        for lane_id, s in lanes:
            lines += [
                "",
                "[[cameras.lanes]]",
                f'lane = "{lane_id}"',
                f"sector1 = {_toml_points(s.sector1_px)}",
                f"sector2 = {_toml_points(s.sector2_px)}",
                f'direction = "{s.direction}"',
            ]
    return "\n".join(lines) + "\n"
