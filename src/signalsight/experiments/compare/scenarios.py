"""What a comparison runs on: scenario specs from ``paper``, ``four-arm`` or TOML files.

A TOML file is a list of ``[[scenario]]`` tables, each with a ``name`` and one of: ``group`` (a
paper group), ``left`` + ``right`` (ring amounts), ``sumocfg``, or ``net`` + ``routes`` (+
``additional``); optionally ``tls``, ``begin``, ``end``, ``warmup``, ``duration``, ``drivers``.
Relative paths are relative to the file::

    [[scenario]]
    name = "main-street"
    sumocfg = "nets/main.sumocfg"
    warmup = 300

    [[scenario]]
    name = "rings-80-20-random-drivers"
    group = "80/20"
    drivers = "sumo"
"""

from __future__ import annotations

import hashlib
import tomllib
from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

from signalsight.experiments.paper.groups import PaperGroup, find_group, paper_groups
from signalsight.sim.netscenario import NetScenario, load_sumocfg, open_net_scenario
from signalsight.sim.scenario import DRIVERS, RingScenario

__all__ = ["ScenarioSpec", "four_arm_spec", "paper_specs", "parse_scenarios"]

_KEYS = {
    "name",
    "group",
    "left",
    "right",
    "sumocfg",
    "net",
    "routes",
    "additional",
    "tls",
    "begin",
    "end",
    "warmup",
    "duration",
    "drivers",
}
FOUR_ARM_END_S = 1800.0
FOUR_ARM_WARMUP_S = 300.0


@dataclass(frozen=True)
class ScenarioSpec:
    """One scenario of a comparison (see the module docstring for the fields)."""

    name: str
    group: str | None = None
    left: int | None = None
    right: int | None = None
    sumocfg: Path | None = None
    net: Path | None = None
    routes: tuple[Path, ...] = ()
    additional: tuple[Path, ...] = ()
    tls: str | None = None
    begin: float | None = None
    end: float | None = None
    warmup: float = 0.0
    duration: float | None = None
    drivers: str = "paper"
    builtin: str | None = field(default=None, compare=False)

    def __post_init__(self) -> None:
        if not self.name or not isinstance(self.name, str):
            raise ValueError(f"a scenario needs a name, got {self.name!r}")
        kinds = [
            self.group is not None,
            self.left is not None or self.right is not None,
            self.sumocfg is not None,
            self.net is not None,
            self.builtin is not None,
        ]
        if sum(kinds) != 1:
            raise ValueError(
                f"scenario {self.name!r}: expected exactly one of group, left + right, sumocfg or "
                "net + routes"
            )
        if (self.left is None) != (self.right is None):
            raise ValueError(f"scenario {self.name!r}: expected both left and right")
        if self.net is not None and not self.routes:
            raise ValueError(f"scenario {self.name!r}: net needs routes")
        if self.drivers not in DRIVERS:
            raise ValueError(
                f"scenario {self.name!r}: drivers must be one of {', '.join(DRIVERS)}, got "
                f"{self.drivers!r}"
            )
        if self.group is not None:
            find_group(self.group)
        for p in (self.sumocfg, self.net, *self.routes, *self.additional):
            if p is not None and not Path(p).is_file():
                raise ValueError(f"scenario {self.name!r}: file {p} does not exist")

    @property
    def is_ring(self) -> bool:
        return self.group is not None or self.left is not None

    @property
    def paper_group(self) -> PaperGroup | None:
        return find_group(self.group) if self.group is not None else None

    def build(self, workdir: Path | None = None) -> RingScenario | NetScenario:
        """The runnable scenario (the built-in four-arm junction is generated into ``workdir``)."""
        if self.group is not None:
            g = find_group(self.group)
            return RingScenario(g.left, g.right, label=g.group)
        if self.left is not None and self.right is not None:
            return RingScenario(self.left, self.right, label=self.name)
        if self.builtin is not None:
            from signalsight.sim.fourarm import build_four_arm

            built = build_four_arm(workdir, end_s=FOUR_ARM_END_S, **FOUR_ARMS[self.builtin])
            return replace(
                load_sumocfg(built.sumocfg, warmup_s=FOUR_ARM_WARMUP_S), name=self.name
            ).check()
        return open_net_scenario(
            sumocfg=self.sumocfg,
            net=self.net,
            routes=self.routes,
            additional=self.additional,
            tls=self.tls,
            begin=self.begin,
            end=self.end,
            warmup=self.warmup,
            duration=self.duration,
            name=self.name,
        )

    def key(self) -> dict[str, Any]:
        """What identifies the scenario's runs: its fields and the content of its files."""
        files = [p for p in (self.sumocfg, self.net, *self.routes, *self.additional) if p]
        return {
            "name": self.name,
            "group": self.group,
            "left": self.left,
            "right": self.right,
            "builtin": self.builtin,
            "tls": self.tls,
            "begin": self.begin,
            "end": self.end,
            "warmup": self.warmup,
            "duration": self.duration,
            "drivers": self.drivers,
            "files": {str(p): _digest(Path(p)) for p in files},
        }


def _digest(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()[:16]


def paper_specs() -> list[ScenarioSpec]:
    """The eight groups of the paper's two experiments."""
    return [ScenarioSpec(name=g.group, group=g.group) for g in paper_groups()]


def _four_arms() -> dict[str, dict[str, Any]]:
    from signalsight.sim.fourarm import BALANCED_DEMAND_VEH_H, PEAK_PROFILE

    return {
        "four-arm": {},
        "four-arm-balanced": {"demand_veh_h": BALANCED_DEMAND_VEH_H},
        "four-arm-peak": {"profile": PEAK_PROFILE},
    }


FOUR_ARMS = _four_arms()  # built-in junctions: the test junction and two it was not tuned on


def four_arm_spec(name: str = "four-arm") -> ScenarioSpec:
    """A built-in four-arm junction (:data:`FOUR_ARMS`), 1800 s with a 300 s warm-up."""
    if name not in FOUR_ARMS:
        raise ValueError(
            f"unknown built-in junction {name!r}: expected one of {', '.join(FOUR_ARMS)}"
        )
    return ScenarioSpec(name=name, builtin=name)


def _from_table(item: dict[str, Any], base: Path, source: Path) -> ScenarioSpec:
    unknown = sorted(set(item) - _KEYS)
    if unknown:
        raise ValueError(
            f"{source}: scenario {item.get('name', '?')!r} has unknown key {unknown[0]!r}"
        )
    if "name" not in item:
        raise ValueError(f"{source}: a [[scenario]] table has no 'name'")

    def path(v: Any) -> Path:
        p = Path(str(v))
        return p if p.is_absolute() else (base / p).resolve()

    def paths(v: Any) -> tuple[Path, ...]:
        items = v if isinstance(v, list) else [v]
        return tuple(path(x) for x in items)

    try:
        return ScenarioSpec(
            name=str(item["name"]),
            group=None if item.get("group") is None else str(item["group"]),
            left=item.get("left"),
            right=item.get("right"),
            sumocfg=path(item["sumocfg"]) if "sumocfg" in item else None,
            net=path(item["net"]) if "net" in item else None,
            routes=paths(item["routes"]) if "routes" in item else (),
            additional=paths(item["additional"]) if "additional" in item else (),
            tls=item.get("tls"),
            begin=item.get("begin"),
            end=item.get("end"),
            warmup=float(item.get("warmup", 0.0)),
            duration=item.get("duration"),
            drivers=str(item.get("drivers", "paper")),
        )
    except ValueError as exc:
        raise ValueError(f"{source}: {exc}") from None


def parse_scenarios(text: str) -> list[ScenarioSpec]:
    """``--scenarios``: comma-separated ``paper``, ``four-arm``, paper group names, TOML files.

    Raises:
        ValueError: an unknown name, a file that is missing or does not parse, a table with a
            missing or unknown field, duplicate names.
    """
    specs: list[ScenarioSpec] = []
    for part in (p.strip() for p in text.split(",")):
        if not part:
            continue
        if part == "paper":
            specs.extend(paper_specs())
        elif part in FOUR_ARMS:
            specs.append(four_arm_spec(part))
        elif part.endswith(".toml"):
            specs.extend(_load_toml(Path(part)))
        else:
            try:
                g = find_group(part)
            except ValueError:
                known = ", ".join(map(repr, FOUR_ARMS))
                raise ValueError(
                    f"unknown scenario {part!r}: expected 'paper', {known}, a paper group or a "
                    "FILE.toml"
                ) from None
            specs.append(ScenarioSpec(name=g.group, group=g.group))
    if not specs:
        raise ValueError("expected at least one scenario in --scenarios, got none")
    names = [s.name for s in specs]
    dupes = sorted({n for n in names if names.count(n) > 1})
    if dupes:
        raise ValueError(f"scenario names must be distinct, got {dupes[0]!r} twice")
    return specs


def _load_toml(path: Path) -> Sequence[ScenarioSpec]:
    if not path.is_file():
        raise ValueError(f"scenario file {path} does not exist")
    try:
        data = tomllib.loads(path.read_text(encoding="utf-8"))
    except tomllib.TOMLDecodeError as exc:
        raise ValueError(f"scenario file {path} does not parse: {exc}") from None
    tables = data.get("scenario")
    if not isinstance(tables, list) or not tables:
        raise ValueError(f"scenario file {path}: expected [[scenario]] tables, found none")
    base = path.resolve().parent
    return [_from_table(t, base, path) for t in tables]
