"""ATSPM measures of a hi-res event log, computed by the ``atspm`` package (ODOT, MIT licence).

We do not reimplement ATSPM: the log and its detector configuration go to
``atspm.SignalDataProcessor`` (DuckDB SQL), and this module only chooses its parameters, reads its
tables back and summarises them per phase:

* arrivals on green (``arrival_on_green`` / ``platoon_ratio``: advance-detector actuations during
  green, shifted forward by the travel time to the stop line) and the platoon ratio, summed over
  the period as ``atspm``'s README prescribes (sum the raw columns, divide once);
* split failures (``split_failures`` per cycle: green occupancy and the first 5 s of red's
  occupancy of the stop-bar zones both ≥ 80 %);
* terminations (gap-out / max-out / force-off counts), yellow and red actuations;
* splits: each phase's green, yellow and red clearance durations from ``atspm``'s ``timeline``
  (its ``splits`` table is MAXTIME-only).

:mod:`signalsight.experiments.evaluate.atspm_figures` draws the Purdue Coordination Diagram and a
split
monitor from the log and those tables.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

from signalsight.control.hires import read_hires, read_sidecar, sidecar_path

if TYPE_CHECKING:
    import pandas as pd

__all__ = [
    "AtspmOptions",
    "AtspmResult",
    "compute",
    "cross_check",
    "phases_of",
]

_TABLES = (
    "actuations",
    "arrival_on_green",
    "platoon_ratio",
    "split_failures",
    "yellow_red",
    "terminations",
    "timeline",
)


@dataclass(frozen=True)
class AtspmOptions:
    """The measures' parameters (``atspm``'s names in brackets).

    Attributes:
        bin_min: aggregation bin, minutes (``bin_size``).
        travel_s: advance detector → stop line travel time, s: actuations are shifted this much
            later (``latency_offset_seconds = -travel_s``); ``None``: from the log's map (the
            advance zone's distance over its lane's speed limit), else 0.
        red_time_s: the start of red whose occupancy counts for a split failure (``red_time``).
        red_occupancy: split failure threshold on that red occupancy.
        green_occupancy: split failure threshold on the green's occupancy.
    """

    bin_min: int = 15
    travel_s: float | None = None
    red_time_s: int = 5
    red_occupancy: float = 0.80
    green_occupancy: float = 0.80

    def __post_init__(self) -> None:
        if isinstance(self.bin_min, bool) or not 1 <= int(self.bin_min) <= 1440:
            raise ValueError(f"--bin must be 1 … 1440 minutes, got {self.bin_min!r}")
        if self.travel_s is not None and not (
            math.isfinite(self.travel_s) and 0 <= self.travel_s <= 60
        ):
            raise ValueError(f"--travel must be 0 … 60 s, got {self.travel_s!r}")
        for name in ("red_occupancy", "green_occupancy"):
            v = getattr(self, name)
            if not 0 < v <= 1:
                raise ValueError(f"{name} must be in (0, 1], got {v!r}")


@dataclass
class AtspmResult:
    """``atspm``'s tables and our per-phase summary of them."""

    log: Path
    options: AtspmOptions
    travel_s: float
    tables: dict[str, pd.DataFrame]
    summary: dict[str, Any]
    detector_config: pd.DataFrame
    raw: pd.DataFrame
    written: list[Path] = field(default_factory=list)
    truth: dict[str, Any] | None = None  # a simulated run's truth, from the map beside its log

    def to_dict(self) -> dict[str, Any]:
        return {
            "log": str(self.log),
            "options": {
                "bin_min": self.options.bin_min,
                "travel_s": self.travel_s,
                "red_time_s": self.options.red_time_s,
                "red_occupancy": self.options.red_occupancy,
                "green_occupancy": self.options.green_occupancy,
            },
            "events": len(self.raw),
            "devices": sorted({int(d) for d in self.raw["DeviceId"].unique()}),
            "period": [str(self.raw["TimeStamp"].min()), str(self.raw["TimeStamp"].max())],
            "phases": self.summary,
            "cross_check": None if self.truth is None else cross_check(self, self.truth),
            "written": [str(p) for p in self.written],
        }


def _import_atspm() -> Any:
    try:
        import atspm
    except ImportError as exc:
        raise ValueError(
            "the ATSPM measures need the atspm package: pip install 'signalsight[atspm]'"
        ) from exc
    return atspm


def _detector_config(log: Path, detectors: Path | None) -> tuple[pd.DataFrame, dict[str, Any]]:
    """The detector configuration: ``detectors`` (atspm's CSV / Parquet, or our map JSON), else
    the map beside the log."""
    import pandas as pd

    source = detectors or sidecar_path(log)
    if not source.is_file():
        raise ValueError(
            f"expected a detector configuration for {log.name}: {sidecar_path(log).name} beside "
            f"it (signalsight writes one with each log) or --detectors FILE "
            f"(DeviceId,Phase,Parameter,Function), found neither"
        )
    if source.suffix.lower() == ".json":
        doc = read_sidecar(source)
        return pd.DataFrame(doc["detector_config"]), doc
    try:
        cfg = (
            pd.read_parquet(source) if source.suffix.lower() == ".parquet" else pd.read_csv(source)
        )
    except (ImportError, ValueError, OSError) as exc:
        raise ValueError(f"{source}: not a readable detector configuration ({exc})") from exc
    want = ["DeviceId", "Phase", "Parameter", "Function"]
    if [c for c in want if c not in cfg.columns]:
        raise ValueError(
            f"{source}: expected the columns {', '.join(want)}, got {list(cfg.columns)}"
        )
    return cfg[want], {}


def _travel_s(doc: Mapping[str, Any]) -> float:
    """Median over advance detectors of (the zone's far end / the lane's speed limit): a
    detector turns on as a front enters the zone's far end."""
    speeds = doc.get("lane_speed_ms") or {}
    out = []
    for d in (doc.get("nema") or {}).get("detectors", []):
        v = speeds.get(d["lane"])
        if d["function"] == "Advance" and v:
            out.append(d["far_m"] / float(v))
    if not out:
        return 0.0
    out.sort()
    return round(out[len(out) // 2], 3)


def compute(
    log: str | Path,
    options: AtspmOptions | None = None,
    *,
    detectors: str | Path | None = None,
) -> AtspmResult:
    """Run ``atspm`` on a hi-res log and summarise its measures per phase.

    Raises:
        ValueError: an unreadable log or configuration, or ``atspm`` missing (the message says).
    """
    import pandas as pd

    options = options or AtspmOptions()
    atspm = _import_atspm()
    log = Path(log)
    raw = read_hires(log)
    if raw.empty:
        raise ValueError(f"{log}: expected hi-res events, got an empty log")
    cfg, doc = _detector_config(log, None if detectors is None else Path(detectors))
    travel = options.travel_s if options.travel_s is not None else _travel_s(doc)
    aggregations = [
        {"name": "has_data", "params": {"no_data_min": 5, "min_data_points": 3}},
        {"name": "actuations", "params": {}},
        {"name": "arrival_on_green", "params": {"latency_offset_seconds": -travel}},
        {"name": "platoon_ratio", "params": {}},
        {
            "name": "split_failures",
            "params": {
                "red_time": options.red_time_s,
                "red_occupancy_threshold": options.red_occupancy,
                "green_occupancy_threshold": options.green_occupancy,
                "by_approach": True,
                "by_cycle": True,
            },
        },
        {"name": "yellow_red", "params": {"latency_offset_seconds": 0}},
        {"name": "terminations", "params": {}},
        {
            "name": "timeline",
            "params": {"min_duration": 0.1, "cushion_time": 1, "maxtime": False, "live": False},
        },
    ]
    params = {
        "raw_data": raw,
        "detector_config": cfg,
        "bin_size": int(options.bin_min),
        "remove_incomplete": False,
        "verbose": 0,
        "aggregations": aggregations,
    }
    tables: dict[str, pd.DataFrame] = {}
    with atspm.SignalDataProcessor(**params) as proc:
        proc.load()
        proc.aggregate()
        for name in _TABLES:
            try:
                tables[name] = proc.conn.query(f"SELECT * FROM {name}").df()
            except Exception:  # a measure the log has no events for leaves no table
                tables[name] = pd.DataFrame()
    summary = _summary(tables, raw)
    return AtspmResult(log, options, travel, tables, summary, cfg, raw, truth=doc.get("truth"))


def phases_of(raw: pd.DataFrame) -> list[int]:
    return sorted({int(p) for p in raw.loc[raw["EventId"] == 1, "Parameter"].unique()})


def _summary(tables: Mapping[str, pd.DataFrame], raw: pd.DataFrame) -> dict[str, Any]:
    out: dict[str, Any] = {}
    pr, sf = tables.get("platoon_ratio"), tables.get("split_failures")
    term, yr, tl = tables.get("terminations"), tables.get("yellow_red"), tables.get("timeline")
    span_s = (raw["TimeStamp"].max() - raw["TimeStamp"].min()).total_seconds()
    for phase in phases_of(raw):
        row: dict[str, Any] = {}
        if pr is not None and not pr.empty and (pr["Phase"] == phase).any():
            p = pr[pr["Phase"] == phase]
            total = float(p["Total_Actuations"].sum())
            green = float(p["Green_Actuations"].sum())
            g_ratio = float(p["Green_Seconds"].sum()) / max(span_s, 1e-9)
            aog = green / total if total else None
            row.update(
                advance_actuations=int(total),
                aog=None if aog is None else round(aog, 4),
                green_ratio=round(g_ratio, 4),
                platoon_ratio=None if aog is None or g_ratio <= 0 else round(aog / g_ratio, 3),
            )
        if sf is not None and not sf.empty and (sf["Phase"] == phase).any():
            s = sf[sf["Phase"] == phase]
            row.update(
                cycles=len(s),
                split_failures=int(s["Split_Failure"].sum()),
                split_failure_rate=round(float(s["Split_Failure"].mean()), 4),
                green_occupancy=round(float(s["Green_Occupancy"].mean()), 3),
                red_occupancy=round(float(s["Red_Occupancy"].mean()), 3),
            )
        if term is not None and not term.empty:
            t = term[term["Phase"] == phase]
            row["terminations"] = {
                str(k): int(v) for k, v in t.groupby("PerformanceMeasure")["Total"].sum().items()
            }
        if yr is not None and not yr.empty and (yr["Phase"] == phase).any():
            y = yr[yr["Phase"] == phase]
            by_state = y.groupby("Signal_State")["Count"].sum()
            row["yellow_actuations"] = int(by_state.get(8, 0))
            row["red_actuations"] = int(by_state.get(10, 0) + by_state.get(11, 0))
        if tl is not None and not tl.empty:
            for cls, key in (("Green", "green_s"), ("Yellow", "yellow_s"), ("Red", "red_s")):
                d = tl[(tl["EventClass"] == cls) & (tl["EventValue"] == phase) & tl["IsValid"]]
                if len(d):
                    row[key] = {
                        "n": len(d),
                        "mean": round(float(d["Duration"].mean()), 2),
                        "min": round(float(d["Duration"].min()), 2),
                        "max": round(float(d["Duration"].max()), 2),
                    }
        out[str(phase)] = row
    return out


def cross_check(result: AtspmResult, truth: Mapping[str, Any]) -> dict[str, Any]:
    """``atspm``'s arrivals on green and split failures against SUMO's truth of the same run
    (:class:`~signalsight.sim.hires.ArrivalTruth`), per phase and over the phases both measure
    (``atspm`` reports nothing for a phase that never turned green): arrivals on green weighted
    by actuations (truth: by arrivals), split failures over cycles (truth: over greens).
    Differences are in percentage points."""
    phases: dict[str, Any] = {}
    sums = {
        "act": 0.0,
        "act_g": 0.0,
        "arr": 0.0,
        "arr_g": 0.0,
        "cyc": 0,
        "sf": 0,
        "gr": 0,
        "tsf": 0,
    }
    for phase, m in result.summary.items():
        t = truth.get(phase, {})
        row: dict[str, Any] = {"aog": m.get("aog"), "aog_truth": t.get("aog")}
        row["split_failure_rate"] = m.get("split_failure_rate")
        row["split_failure_rate_truth"] = t.get("split_failure_rate")
        for a, b, key in (
            ("aog", "aog_truth", "aog_diff_pp"),
            ("split_failure_rate", "split_failure_rate_truth", "split_failure_diff_pp"),
        ):
            row[key] = (
                None if row[a] is None or row[b] is None else round(100 * (row[a] - row[b]), 2)
            )
        phases[phase] = row
        # over the phases both sides measure: atspm reports none for a phase never served
        if m.get("aog") is not None and t.get("aog") is not None:
            sums["act"] += m["advance_actuations"]
            sums["act_g"] += m["aog"] * m["advance_actuations"]
            sums["arr"] += t["arrivals"]
            sums["arr_g"] += t["aog"] * t["arrivals"]
        if m.get("split_failure_rate") is not None and t.get("split_failure_rate") is not None:
            sums["cyc"] += m["cycles"]
            sums["sf"] += m["split_failures"]
            sums["gr"] += t["greens"]
            sums["tsf"] += t["split_failures"]
    aog = sums["act_g"] / sums["act"] if sums["act"] else None
    aog_t = sums["arr_g"] / sums["arr"] if sums["arr"] else None
    sfr = sums["sf"] / sums["cyc"] if sums["cyc"] else None
    sfr_t = sums["tsf"] / sums["gr"] if sums["gr"] else None
    return {
        "aog": aog,
        "aog_truth": aog_t,
        "aog_diff_pp": None if aog is None or aog_t is None else round(100 * (aog - aog_t), 2),
        "split_failures": sums["sf"],
        "cycles": sums["cyc"],
        "split_failure_rate": sfr,
        "split_failure_rate_truth": sfr_t,
        "split_failure_diff_pp": None
        if sfr is None or sfr_t is None
        else round(100 * (sfr - sfr_t), 2),
        "phases": phases,
    }
