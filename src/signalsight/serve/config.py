"""What ``signalsight serve --config intersection.toml`` reads, checked before anything starts.

Two kinds of site, one file format (see ``examples/serve/*.toml``):

* **simulated** — a ``[sumo]`` table: the paper's rings (``rings = "80/20"``) or a SUMO net with
  routes and a traffic light id. The cameras are the synthetic cameras of the running simulation
  (pixels only), the signal head is the SUMO junction;
* **real cameras** — a ``[junction]`` table (its stages as per-link strings, or a SUMO net + tls id
  to read them from) and one ``[[cameras]]`` table per approach camera: its source (a video file,
  an ``rtsp://`` / ``http://`` stream or a camera index), its image size, optionally its
  calibration (``calibration = "north.toml"``, written by ``signalsight camera calibrate``) and
  each lane it counts: its sectors in pixels, or its lane in the calibration
  (``calibrated = "north_0"``), which also gives the lane's queue zone and ruler (the approach
  view the controllers that read queues need). The signal head is the dry-run head
  (:mod:`signalsight.control.heads`), or an NTCIP 1202 controller in the cabinet (``[head]
  kind = "ntcip"``, ``target = "HOST:PORT"``, ``community_file = "F"``; see
  :mod:`signalsight.control.ntcip`).

Every error names the table and key and says what was expected and what came.
"""

from __future__ import annotations

import tomllib
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

from signalsight.control.junction import Junction
from signalsight.control.ntcip_snmp import NtcipSettings, parse_target, read_community
from signalsight.control.timing import TimingRules
from signalsight.serve.camera_config import (
    CameraConfig,
    missing_camera_input,
    parse_camera,
    parse_junction,
)
from signalsight.serve.tables import ConfigError, _number, _rel, _rules, _table, _unknown, _where

__all__ = [
    "HEADS",
    "CameraConfig",
    "ConfigError",
    "ServeConfig",
    "SumoSite",
    "demo_config",
    "load_config",
    "with_head",
]

HEADS = ("sumo", "dry-run", "ntcip")
_NTCIP_KEYS = {"target", "community_file", "backup_time_s", "timeout_s", "lag_s"}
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
    ntcip: NtcipSettings | None = None  # the controller behind the "ntcip" head
    vision: dict[str, Any] = field(default_factory=dict)
    cameras: tuple[CameraConfig, ...] = ()
    interval_s: float = 60.0
    step_s: float = 0.2
    source: str = ""

    @property
    def simulated(self) -> bool:
        return self.sumo is not None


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
    _unknown(f"{source}: [head]", head_table, {"kind"} | _NTCIP_KEYS)
    head = head_table.get("kind", "sumo" if sumo_table is not None else "dry-run")
    if head not in HEADS:
        raise ConfigError(
            f"{source}: [head].kind: expected one of {', '.join(HEADS)}, got {head!r}"
        )
    ntcip = _ntcip(base, source, head, head_table)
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
        ntcip=ntcip,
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
            f"{source}: [head].kind 'sumo' needs a [sumo] site; real cameras use 'dry-run' or "
            "'ntcip'"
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
        junction = parse_junction(f"{source}: [junction]", jt, amber, all_red)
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
    cameras = tuple(
        parse_camera(base, f"{source}: cameras[{k}]", c, lanes) for k, c in enumerate(cams)
    )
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
    lacking = missing_camera_input(controller, cameras)
    if lacking is not None:
        raise ConfigError(f"{source}: [controller].name: {lacking}")
    return ServeConfig(junction=junction, rules=rules, cameras=cameras, **common)


def _ntcip(base: Path, source: str, head: str, table: dict[str, Any]) -> NtcipSettings | None:
    """The ``[head]`` table's NTCIP settings (``None`` for another head)."""
    given = sorted(set(table) & _NTCIP_KEYS)
    if head != "ntcip":
        if given:
            raise ConfigError(
                f"{source}: [head]: {', '.join(given)} go with kind = 'ntcip', got kind {head!r}"
            )
        return None
    where = f"{source}: [head]"
    for key in ("target", "community_file"):
        if key not in table:
            raise ConfigError(
                f"{where}.{key}: kind 'ntcip' needs target = 'HOST:PORT' and community_file = "
                "'FILE' (the SNMP community, one line)"
            )
    return _ntcip_settings(
        where,
        table["target"],
        _rel(base, table["community_file"], f"{where}.community_file"),
        backup_time_s=table.get("backup_time_s", 5),
        timeout_s=table.get("timeout_s", 0.5),
        lag_s=table.get("lag_s", 0.5),
    )


def _ntcip_settings(
    where: str,
    target: Any,
    community_file: Path,
    *,
    backup_time_s: Any = 5,
    timeout_s: Any = 0.5,
    lag_s: Any = 0.5,
) -> NtcipSettings:
    """Checked NTCIP settings; each error one line naming ``where``."""
    if not isinstance(target, str):
        raise ConfigError(f"{where}.target: expected 'HOST:PORT', got {target!r}")
    try:
        parsed = parse_target(target)
        community = read_community(community_file)
    except ValueError as exc:
        raise ConfigError(f"{where}: {exc}") from None
    if isinstance(backup_time_s, bool) or not isinstance(backup_time_s, int):
        raise ConfigError(
            f"{where}.backup_time_s: expected whole seconds 1 … 65535, got {backup_time_s!r}"
        )
    try:
        return NtcipSettings(
            parsed,
            community,
            backup_time_s=backup_time_s,
            timeout_s=_number(f"{where}.timeout_s", timeout_s),
            lag_s=_number(f"{where}.lag_s", lag_s, strict=False),
        )
    except ValueError as exc:
        raise ConfigError(f"{where}: {exc}") from None


def with_head(
    config: ServeConfig,
    kind: str | None = None,
    *,
    target: str | None = None,
    community_file: Path | None = None,
) -> ServeConfig:
    """``config`` with the command line's ``--head`` / ``--target`` / ``--community-file``
    (each one given replaces the configuration's)."""
    if kind is None and target is None and community_file is None:
        return config
    kind = kind or ("ntcip" if config.ntcip is not None or target else config.head)
    if kind not in HEADS:
        raise ConfigError(f"--head: expected one of {', '.join(HEADS)}, got {kind!r}")
    if config.simulated and kind != "sumo":
        raise ConfigError(
            f"--head {kind}: a simulated site (--demo or [sumo]) is driven through SUMO; "
            "the dry-run and NTCIP heads need --config with a [junction] and its cameras"
        )
    if not config.simulated and kind == "sumo":
        raise ConfigError("--head sumo needs a [sumo] site; real cameras use dry-run or ntcip")
    if kind != "ntcip":
        if target is not None or community_file is not None:
            raise ConfigError(f"--target and --community-file go with --head ntcip, got {kind}")
        return replace(config, head=kind, ntcip=None)
    old = config.ntcip
    try:
        parsed = parse_target(target) if target is not None else None
        community = read_community(community_file) if community_file is not None else None
    except ValueError as exc:
        raise ConfigError(f"--head ntcip: {exc}") from None
    parsed = parsed or (old.target if old is not None else None)
    community = community or (old.community if old is not None else None)
    if parsed is None:
        raise ConfigError("--head ntcip: expected --target HOST:PORT (or [head].target)")
    if community is None:
        raise ConfigError(
            "--head ntcip: expected --community-file FILE (the SNMP community on one line, or "
            "[head].community_file)"
        )
    settings = old or NtcipSettings(parsed, community)  # the table's other settings, or defaults
    return replace(
        config, head="ntcip", ntcip=replace(settings, target=parsed, community=community)
    )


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
        from signalsight.experiments.paper.groups import find_group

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
