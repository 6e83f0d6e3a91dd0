"""Bring your own junction: a SUMO network with its routes (a ``.sumocfg``, or net + routes).

:class:`NetScenario` holds the files and the period; :func:`load_sumocfg` reads a SUMO
configuration; :meth:`NetScenario.check` turns every problem a user can make (a missing file, a
routes file that does not parse, an additional file that is not one, ``begin >= end``) into one
``ValueError`` naming the file or value, before anything runs. :func:`additional_files_args` makes
the one ``--additional-files`` option of a run: the scenario's files (the user's, a sumocfg's) and
ours (the program of SUMO's logic, the signal-state record) in one list — SUMO refuses the option
twice, and its command line overrides a sumocfg's value, so that list is the whole set.
:func:`lane_demand_veh_h` counts the routes' demand per approach lane for Webster's fixed plan.
"""

from __future__ import annotations

import itertools
import math
import xml.etree.ElementTree as ET
from collections.abc import Sequence
from dataclasses import dataclass, replace
from pathlib import Path

from signalsight.control.junction import Junction

__all__ = [
    "ADDITIONAL_ROOTS",
    "NetScenario",
    "additional_files_args",
    "check_additional_file",
    "lane_demand_veh_h",
    "load_sumocfg",
    "open_net_scenario",
]

DEFAULT_BEGIN_S = 0.0
DEFAULT_END_S = 3600.0
#: root elements of an additional file: SUMO's own, its short form in SUMO's tools, and a routes
#: file (vTypes and routes are often loaded as additional files)
ADDITIONAL_ROOTS = ("additional", "add", "routes")
_EXPECTED_ADDITIONAL = "expected a SUMO additional file, XML with root <additional>"


def check_additional_file(path: Path) -> Path:
    """``path`` if it is a SUMO additional file, else a one-line ``ValueError`` saying what was
    expected and what came (a missing file, not XML, another root element)."""
    path = Path(path)
    if not path.exists():
        raise ValueError(f"additional file {path} does not exist; {_EXPECTED_ADDITIONAL}")
    if not path.is_file():
        raise ValueError(f"additional file {path} is not a file; {_EXPECTED_ADDITIONAL}")
    if "," in str(path):
        raise ValueError(
            f"additional file {path}: SUMO separates its files with commas, so a path may not "
            "hold one; rename the file or its folder"
        )
    try:
        tag = ET.parse(path).getroot().tag.rpartition("}")[2]  # {namespace}tag -> tag
    except ET.ParseError as exc:
        raise ValueError(
            f"additional file {path} is not XML ({exc}); {_EXPECTED_ADDITIONAL}"
        ) from None
    if tag not in ADDITIONAL_ROOTS:
        raise ValueError(
            f"additional file {path} has root <{tag}>; expected <additional> (or <add>, <routes>)"
        )
    return path


def additional_files_args(*groups: Sequence[Path]) -> list[str]:
    """The one ``--additional-files`` option for all ``groups`` of files, in order, each file
    once (``[]`` for none). SUMO loads them in this order, and this value replaces a sumocfg's.

    >>> additional_files_args([Path("a.xml")], [Path("b.xml"), Path("a.xml")])
    ['--additional-files', 'a.xml,b.xml']
    >>> additional_files_args([], [])
    []
    """
    files: dict[str, None] = {}
    for group in groups:
        for p in group:
            text = str(p)
            if "," in text:
                raise ValueError(f"additional file {text}: a path may not hold a comma for SUMO")
            files.setdefault(text, None)
    return ["--additional-files", ",".join(files)] if files else []


def _parse_xml(path: Path, what: str) -> ET.Element:
    if not path.is_file():
        raise ValueError(f"{what} {path} does not exist")
    try:
        return ET.parse(path).getroot()
    except ET.ParseError as exc:
        raise ValueError(f"{what} {path} does not parse as XML: {exc}") from None


@dataclass(frozen=True)
class NetScenario:
    """A user's SUMO junction.

    Attributes:
        net_file: the ``.net.xml``.
        route_files: route files (vehicles, trips, flows).
        additional_files: additional files (vTypes, detectors, outputs, programs ...): the
            user's, a sumocfg's, or both; the runner passes them with its own in one
            ``--additional-files`` (:func:`additional_files_args`).
        tls_id: the traffic light to control; ``None`` when the net has exactly one.
        begin_s: simulation begin.
        end_s: simulation end.
        warmup_s: vehicles departing before ``begin_s + warmup_s`` are left out of the metrics.
        name: a label for the scenario (default: the net file's stem).
        sumocfg: the configuration file it came from, if any (SUMO reads it too, so its other
            settings — teleporting, lane-change model — hold).
    """

    net_file: Path
    route_files: tuple[Path, ...] = ()
    additional_files: tuple[Path, ...] = ()
    tls_id: str | None = None
    begin_s: float = DEFAULT_BEGIN_S
    end_s: float = DEFAULT_END_S
    warmup_s: float = 0.0
    name: str = ""
    sumocfg: Path | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "net_file", Path(self.net_file))
        object.__setattr__(self, "route_files", tuple(Path(p) for p in self.route_files))
        object.__setattr__(self, "additional_files", tuple(Path(p) for p in self.additional_files))
        if not self.name:
            object.__setattr__(self, "name", self.net_file.name.removesuffix(".net.xml"))
        for label, v in (("begin", self.begin_s), ("end", self.end_s), ("warmup", self.warmup_s)):
            if not math.isfinite(v):
                raise ValueError(f"--{label} must be a finite number of seconds, got {v}")
        if self.begin_s >= self.end_s:
            raise ValueError(
                f"--begin must be before --end, got begin {self.begin_s:g} s and end "
                f"{self.end_s:g} s"
            )
        if not 0 <= self.warmup_s < self.end_s - self.begin_s:
            raise ValueError(
                f"--warmup must be >= 0 and shorter than the run ({self.end_s - self.begin_s:g} "
                f"s), got {self.warmup_s:g} s"
            )

    @property
    def duration_s(self) -> float:
        return self.end_s - self.begin_s

    @property
    def measured_from_s(self) -> float:
        return self.begin_s + self.warmup_s

    def check(self) -> NetScenario:
        """Raise a one-line ``ValueError`` for a missing or unparsable file, or an additional file
        that is not one; return ``self``."""
        root = _parse_xml(self.net_file, "network")
        if root.tag != "net":
            raise ValueError(f"network {self.net_file} is not a SUMO .net.xml (root <{root.tag}>)")
        if not self.route_files:
            raise ValueError(f"scenario {self.name!r} has no routes: expected --routes FILE")
        for path in self.route_files:
            root = _parse_xml(path, "routes file")
            if root.tag != "routes":
                raise ValueError(f"routes file {path} has root <{root.tag}>, expected <routes>")
        for path in self.additional_files:
            check_additional_file(path)
        return self

    def sumo_args(self) -> list[str]:
        """SUMO's command-line arguments for the net, routes and period.

        The additional files are not among them: SUMO takes ``--additional-files`` once, so the
        runner passes :attr:`additional_files` together with its own files in one option
        (:func:`additional_files_args`); with a sumocfg that list replaces the file's value, which
        it holds.
        """
        args = ["-c", str(self.sumocfg)] if self.sumocfg is not None else []
        args += ["--net-file", str(self.net_file)]
        args += ["--route-files", ",".join(str(p) for p in self.route_files)]
        args += ["--begin", f"{self.begin_s:g}", "--end", f"{self.end_s:g}"]
        return args


def _files(value: str | None, base: Path) -> tuple[Path, ...]:
    if not value:
        return ()
    return tuple((base / v.strip()).resolve() for v in value.replace(" ", ",").split(",") if v)


def load_sumocfg(
    path: Path,
    *,
    tls_id: str | None = None,
    begin_s: float | None = None,
    end_s: float | None = None,
    warmup_s: float = 0.0,
) -> NetScenario:
    """A :class:`NetScenario` from a SUMO configuration; ``begin_s`` / ``end_s`` override its
    period (default: the file's, else 0 and 3600 s).

    Raises:
        ValueError: the file is missing or does not parse, it names no network, or a file it
            names is missing.
    """
    path = Path(path)
    root = _parse_xml(path, "sumocfg")
    base = path.resolve().parent

    def value(section: str, key: str) -> str | None:
        for sec in root.iter(section):
            for el in sec:
                if el.tag == key:
                    return el.get("value")
        found = root.find(f".//{key}")
        return None if found is None else found.get("value")

    nets = _files(value("input", "net-file"), base)
    if not nets:
        raise ValueError(f"sumocfg {path} names no <net-file>")
    routes = _files(value("input", "route-files"), base)
    additional = _files(value("input", "additional-files"), base)
    for p in (*nets, *routes, *additional):
        if not p.is_file():
            raise ValueError(f"sumocfg {path} points at a missing file: {p}")

    def seconds(key: str, default: float) -> float:
        text = value("time", key)
        if text is None:
            return default
        try:
            return float(text)
        except ValueError:
            raise ValueError(f"sumocfg {path}: <{key}> must be seconds, got {text!r}") from None

    return NetScenario(
        net_file=nets[0],
        route_files=routes,
        additional_files=additional,
        tls_id=tls_id,
        begin_s=seconds("begin", DEFAULT_BEGIN_S) if begin_s is None else begin_s,
        end_s=seconds("end", DEFAULT_END_S) if end_s is None else end_s,
        warmup_s=warmup_s,
        name=path.name.removesuffix(".sumocfg"),
        sumocfg=path.resolve(),
    )


def open_net_scenario(
    *,
    sumocfg: Path | None = None,
    net: Path | None = None,
    routes: Sequence[Path] = (),
    additional: Sequence[Path] = (),
    tls: str | None = None,
    begin: float | None = None,
    end: float | None = None,
    warmup: float = 0.0,
    duration: float | None = None,
    name: str = "",
) -> NetScenario:
    """A checked :class:`NetScenario` from a sumocfg or a net with routes, the way ``simulate``
    and ``compare`` take them: ``begin`` / ``end`` override the period (default: the sumocfg's,
    else 0 and 3600 s); ``duration`` sets ``end = begin + duration`` when ``end`` is not given;
    ``additional`` files beside a sumocfg are loaded after the sumocfg's own.

    Raises:
        ValueError: both or neither of sumocfg and net, routes beside a sumocfg, a net without
            routes, or what :meth:`NetScenario.check` finds.
    """
    if (sumocfg is None) == (net is None):
        raise ValueError("give either --sumocfg or --net/--routes, not both")
    if sumocfg is not None:
        if routes:
            raise ValueError("--routes come from the sumocfg; give --net instead")
        scenario = load_sumocfg(sumocfg, tls_id=tls, begin_s=begin, end_s=end, warmup_s=warmup)
        if additional:
            own = {p.resolve() for p in scenario.additional_files}
            more = tuple(p for p in map(Path, additional) if p.resolve() not in own)
            scenario = replace(scenario, additional_files=(*scenario.additional_files, *more))
    else:
        if not routes:
            raise ValueError("--net needs --routes FILE (the vehicles to simulate)")
        scenario = NetScenario(
            net_file=Path(net),  # type: ignore[arg-type]
            route_files=tuple(routes),
            additional_files=tuple(additional),
            tls_id=tls,
            begin_s=DEFAULT_BEGIN_S if begin is None else begin,
            end_s=DEFAULT_END_S if end is None else end,
            warmup_s=warmup,
        )
    if duration is not None and end is None:
        scenario = replace(scenario, end_s=scenario.begin_s + duration)
    if name:
        scenario = replace(scenario, name=name)
    return scenario.check()


def _depart_times(el: ET.Element, end_s: float) -> list[float]:
    """Departure times of a ``<vehicle>``, ``<trip>`` or ``<flow>`` (flows expanded; random
    flows at their expected rate)."""
    if el.tag in ("vehicle", "trip"):
        try:
            return [float(el.get("depart", "0"))]
        except ValueError:  # "triggered", "containerTriggered", ...
            return []
    begin = float(el.get("begin", "0"))
    stop = min(float(el.get("end", str(end_s))), end_s)
    span = max(stop - begin, 0.0)
    if el.get("number") is not None:
        n = int(float(el.get("number", "0")))
    elif el.get("vehsPerHour") is not None:
        n = round(float(el.get("vehsPerHour", "0")) * span / 3600.0)
    elif el.get("period") is not None:
        text = el.get("period", "1")
        rate = text[4:-1] if text.startswith("exp(") else None
        n = round(span * float(rate)) if rate is not None else round(span / float(text))
    elif el.get("probability") is not None:
        n = round(span * float(el.get("probability", "0")))
    else:
        n = 0
    return [begin + span * (k + 0.5) / n for k in range(n)] if n > 0 else []


def lane_demand_veh_h(scenario: NetScenario, junction: Junction, *, net=None) -> dict[str, float]:
    """Hourly demand per approach lane of ``junction`` from the scenario's routes, over the
    measured period (after the warm-up).

    A vehicle's movement is the pair of edges it drives through the junction (routes as given;
    trips routed along the shortest path); it is split evenly over the lanes that carry that
    movement, as SUMO's ``tlsCycleAdaptation.py`` does.
    """
    import sumolib

    net = net or sumolib.net.readNet(str(scenario.net_file))
    link_edges: dict[tuple[str, str], list[str]] = {}
    for lane_in, lane_out in zip(junction.link_lanes, junction.link_out_lanes, strict=True):
        key = (lane_in.rsplit("_", 1)[0], lane_out.rsplit("_", 1)[0])
        if lane_in not in link_edges.setdefault(key, []):
            link_edges[key].append(lane_in)
    demand: dict[str, float] = dict.fromkeys(junction.lanes, 0.0)
    start, stop = scenario.measured_from_s, scenario.end_s
    hours = (stop - start) / 3600.0
    routes: dict[str, list[str]] = {}
    cache: dict[tuple[str, str], list[str]] = {}
    for path in scenario.route_files:
        for el in ET.parse(path).getroot().iter():
            if el.tag == "route" and el.get("id"):
                routes[el.get("id", "")] = el.get("edges", "").split()
            if el.tag not in ("vehicle", "trip", "flow"):
                continue
            times = [t for t in _depart_times(el, stop) if start <= t < stop]
            if not times:
                continue
            edges = _edges_of(el, routes, net, cache)
            for a, b in itertools.pairwise(edges):
                lanes = link_edges.get((a, b))
                if lanes:
                    for lane in lanes:
                        demand[lane] += len(times) / len(lanes) / hours
    return demand


def _edges_of(el: ET.Element, routes: dict[str, list[str]], net, cache) -> Sequence[str]:
    child = el.find("route")
    if child is not None:
        return child.get("edges", "").split()
    if el.get("route"):
        return routes.get(el.get("route", ""), [])
    frm, to = el.get("from"), el.get("to")
    if not frm or not to:
        return []
    if (frm, to) not in cache:
        try:
            path, _ = net.getShortestPath(net.getEdge(frm), net.getEdge(to))
        except KeyError:
            path = None
        cache[(frm, to)] = [e.getID() for e in path] if path else [frm, to]
    return cache[(frm, to)]
