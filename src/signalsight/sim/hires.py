"""A run's hi-res event log: what the head showed and what the detectors saw, as Indiana events.

:class:`HiResFeed` is fed by :class:`~signalsight.sim.wiring.Wiring` once per step. The phase
events come from the per-link string the light displayed (ours through the guard, or SUMO's own
logic); why each green ended comes from the controller (ours: at its maximum a max-out, ended by
a timing plan a force-off, ended on demand a gap-out; SUMO's actuated / delay-based logic: at the
program phase's ``maxDur`` a max-out, else a gap-out). The detector events come from

* the truth sensor: SUMO's vehicles over each channel's stretch of lane (a vehicle occupies
  ``[front, front + length]`` metres upstream of the stop line), read after every step;
* the vision sensor: the channel's zone on the cameras (:func:`~signalsight.sim.vision_loop.
  detector_zones`), on while a box centre is in it — pixels only.

Evaluation only (never a control path): :class:`ArrivalTruth` records, from SUMO, each vehicle's
arrival at its stop line or at the back of its queue and the queue each green left behind — the
ground truth that ``signalsight atspm`` 's arrivals on green and split failures are held against.
"""

from __future__ import annotations

import bisect
import datetime as dt
import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from types import ModuleType
from typing import TYPE_CHECKING, Any

from signalsight.control.hires import (
    DEFAULT_START,
    HiResRecorder,
    Termination,
    write_hires,
    write_sidecar,
)
from signalsight.control.junction import GREEN_CHARS
from signalsight.control.nema import DEFAULT_ADVANCE_M, NemaMap, phase_colour

if TYPE_CHECKING:
    from signalsight.sim.setup import Prepared
    from signalsight.sim.vision_loop import VisionLoop

__all__ = ["ArrivalTruth", "HiResFeed", "nema_map_for"]

_HALTED_MS = 0.1  # SUMO's halting speed (m/s): a vehicle slower than this is queued


def nema_map_for(
    sumo: ModuleType, prepared: Prepared, advance_m: float | None = None, *, vision: bool = False
) -> NemaMap:
    """The default :class:`NemaMap` of a prepared junction, with its lanes' lengths; under the
    vision sensor (``vision``) the advance zones half way along the cameras' view (a camera sees
    ``VIEW_M`` of each approach and boxes far away are small), not at the loops' distance."""
    from signalsight.sim.setup import VIEW_M

    if advance_m is None:
        advance_m = min(DEFAULT_ADVANCE_M, VIEW_M / 2) if vision else DEFAULT_ADVANCE_M
    lengths = {lane: float(sumo.lane.getLength(lane)) for lane in prepared.junction.lanes}
    return NemaMap.from_junction(prepared.junction, lane_lengths_m=lengths, advance_m=advance_m)


@dataclass(frozen=True)
class _OnLane:
    """One vehicle on an approach lane after a step: metres of the lane still ahead of its front,
    its length, speed and the time it has lost so far (SUMO's ``timeLoss``)."""

    vid: str
    to_go_m: float
    length_m: float
    speed_ms: float
    time_loss_s: float


def _read_lanes(sumo: ModuleType, lengths: Mapping[str, float]) -> dict[str, list[_OnLane]]:
    """Every vehicle on the detector lanes, read once a step for the detectors and the truth."""
    v = sumo.vehicle
    return {
        lane: [
            _OnLane(
                vid,
                length - float(v.getLanePosition(vid)),
                float(v.getLength(vid)),
                float(v.getSpeed(vid)),
                float(v.getTimeLoss(vid)),
            )
            for vid in sumo.lane.getLastStepVehicleIDs(lane)
        ]
        for lane, length in lengths.items()
    }


class _SumoDetectors:
    """Each channel's occupancy from SUMO's vehicles (the truth sensor's loops), with each edge's
    time interpolated inside the step from the vehicle's speed (as SUMO's own induction loops
    do), so the log is not quantised to the step."""

    def __init__(self, nema: NemaMap, step_s: float) -> None:
        self.step_s = step_s
        self.channels = [(d.channel, d.lane, d.near_m, d.far_m) for d in nema.detectors]
        self._on: dict[int, bool] = {}

    def read(self, t_s: float, lanes: Mapping[str, list[_OnLane]]) -> list[tuple[float, int, bool]]:
        """The edges in the step that ended at ``t_s``: ``(time, channel, on)``, in time order."""
        spans = {
            lane: [(c.to_go_m, c.to_go_m + c.length_m, c.speed_ms) for c in cars]
            for lane, cars in lanes.items()
        }
        edges = []
        for ch, lane, near, far in self.channels:
            inside = [(f, r, sp) for f, r, sp in spans[lane] if f < far and r > near]
            on = bool(inside)
            if on == self._on.get(ch, False):
                continue
            self._on[ch] = on
            if on:  # the front that entered furthest back in time: the deepest one in the zone
                back = max((far - f) / sp if sp > 0 else 0.0 for f, _, sp in inside)
            else:  # the last rear left the zone at ``near``: the vehicle now just beyond it
                leaving = [(near - r) / sp for _, r, sp in spans[lane] if r <= near and sp > 0]
                back = min(leaving) if leaving else 0.0
            edges.append((t_s - min(max(back, 0.0), self.step_s), ch, on))
        return sorted(edges)


@dataclass
class ArrivalTruth:
    """SUMO's truth for the ATSPM cross-check (evaluation only).

    Per approach lane, each vehicle's *arrival* at the stop line as queueing theory counts it:
    the time it would have reached the stop line undelayed — its crossing time less the time it
    lost on the lane (SUMO's ``timeLoss`` at the crossing minus at its entry) — judged against
    the signal its lane showed then. And per green of a phase, the queue it left: the vehicles
    that had arrived (undelayed) before it ended and had still not crossed when its yellow ended
    (a *split failure* when there is one, what ``atspm``'s occupancies stand for: demand the green
    did not serve), and the vehicles halted when it began that were still on the lane when it
    ended (a *cycle failure*, the stricter sense: the green did not clear the queue it found).
    """

    lanes: Mapping[str, int]  # lane -> phase
    arrivals: list[dict[str, Any]] = field(default_factory=list)
    greens: list[dict[str, Any]] = field(default_factory=list)
    _seen: dict[str, dict[str, tuple[float, float, float, float, float]]] = field(
        default_factory=dict
    )
    _lane_green: dict[str, list[tuple[float, bool]]] = field(default_factory=dict)
    _on_lane: dict[str, set[str]] = field(default_factory=dict)
    _open: dict[int, dict[str, Any]] = field(default_factory=dict)
    _last_green: dict[int, dict[str, Any]] = field(default_factory=dict)  # its red start to come

    def observe(self, t_s: float, lanes: Mapping[str, list[_OnLane]]) -> None:
        """The vehicles on the lanes at ``t_s`` (after a step)."""
        for lane, phase in self.lanes.items():
            cars = lanes.get(lane, [])
            ids = {c.vid for c in cars}
            seen = self._seen.setdefault(lane, {})
            for c in cars:
                entry = seen[c.vid][0] if c.vid in seen else c.time_loss_s
                seen[c.vid] = (entry, c.time_loss_s, t_s, c.to_go_m, c.speed_ms)
            for vid in self._on_lane.get(lane, set()) - ids:  # crossed in the last step
                entry, loss, last_s, to_go, speed = seen.pop(vid)
                # when, in the step, it crossed: its last distance to go at its last speed
                crossed = min(last_s + (to_go / speed if speed > 0 else 0.0), t_s)
                at = crossed - (loss - entry)
                self.arrivals.append(
                    {
                        "t_s": at,
                        "crossed_s": crossed,
                        "lane": lane,
                        "phase": phase,
                        "green": self._green_at(lane, at),
                    }
                )
            self._on_lane[lane] = ids

    def signal(
        self,
        sumo: ModuleType,
        t_s: float,
        green: Mapping[str, bool],
        phase_colour: Mapping[int, str],
    ) -> None:
        """The light changed at ``t_s``: per lane whether it shows green, per phase its colour
        (``G``, ``y``, ``r``)."""
        for lane in self.lanes:
            history = self._lane_green.setdefault(lane, [])
            g = bool(green.get(lane, False))
            if not history or history[-1][1] != g:
                history.append((t_s, g))
        v = sumo.vehicle
        for phase, colour in phase_colour.items():
            is_green = colour == "G"
            if colour == "r" and phase in self._last_green:
                self._last_green[phase].setdefault("red_s", t_s)
            open_ = self._open.get(phase)
            if is_green and open_ is None:
                queued = {
                    vid
                    for lane, p in self.lanes.items()
                    if p == phase
                    for vid in self._on_lane.get(lane, set())
                    if float(v.getSpeed(vid)) < _HALTED_MS
                }
                self._open[phase] = {"phase": phase, "start_s": t_s, "queued": queued}
            elif not is_green and open_ is not None:
                left = {
                    vid
                    for lane, p in self.lanes.items()
                    if p == phase
                    for vid in self._on_lane.get(lane, set())
                }
                self._last_green[phase] = {
                    "phase": phase,
                    "start_s": open_["start_s"],
                    "end_s": t_s,
                    "queued": len(open_["queued"]),
                    "left_behind": len(open_["queued"] & left),
                }
                self.greens.append(self._last_green[phase])
                del self._open[phase]

    def _green_at(self, lane: str, t_s: float) -> bool:
        history = self._lane_green.get(lane, [])
        k = bisect.bisect_right(history, t_s + 1e-9, key=lambda change: change[0])
        return history[k - 1][1] if k else False

    @staticmethod
    def _residual(green: Mapping[str, Any], arrivals: list[dict[str, Any]]) -> int:
        """Vehicles that had arrived (undelayed) before the green ended and were still short of
        the stop line when its yellow ended: the queue the green left."""
        red = green.get("red_s")
        if red is None:
            return 0
        return sum(1 for a in arrivals if a["t_s"] < green["end_s"] and a["crossed_s"] > red)

    def summary(self, from_s: float = -math.inf) -> dict[str, Any]:
        """Per phase: arrivals, the share on green, greens and the share that failed."""
        out: dict[str, Any] = {}
        for phase in sorted(set(self.lanes.values())):
            arr = [a for a in self.arrivals if a["phase"] == phase and a["t_s"] >= from_s]
            grs = [g for g in self.greens if g["phase"] == phase and g["start_s"] >= from_s]
            failed = [g for g in grs if self._residual(g, arr) > 0]
            strict = [g for g in grs if g["left_behind"] > 0]
            out[str(phase)] = {
                "arrivals": len(arr),
                "aog": sum(a["green"] for a in arr) / len(arr) if arr else None,
                "greens": len(grs),
                "split_failures": len(failed),
                "split_failure_rate": len(failed) / len(grs) if grs else None,
                "cycle_failures": len(strict),
                "cycle_failure_rate": len(strict) / len(grs) if grs else None,
            }
        return out


class HiResFeed:
    """Feeds a :class:`HiResRecorder` from a running junction, and writes the log at the end.

    Args:
        sumo: the running SUMO.
        prepared: the junction.
        nema: its phase and detector map (default: :func:`nema_map_for`, with the advance zones
            half way along the cameras' view under the vision sensor).
        vision: the run's cameras (the detectors are then the cameras' zones), or ``None`` (the
            truth sensor: SUMO's vehicles over the zones).
        plan_based: our controller ends greens from a timing plan (fixed, Webster): an early end
            is a force-off, not a gap-out.
        sumo_logic: SUMO's own logic runs the light (its terminations from its program).
        start: the wall-clock time of t = 0 s.
        truth: also record :class:`ArrivalTruth` (evaluation only).
    """

    def __init__(
        self,
        sumo: ModuleType,
        prepared: Prepared,
        *,
        nema: NemaMap | None = None,
        vision: VisionLoop | None = None,
        plan_based: bool = False,
        sumo_logic: bool = False,
        start: dt.datetime = DEFAULT_START,
        device_id: int = 1,
        truth: bool = True,
        step_s: float = 0.2,
    ) -> None:
        self.sumo = sumo
        self.step_s = step_s
        self.prepared = prepared
        self.nema = nema or nema_map_for(sumo, prepared, vision=vision is not None)
        self.recorder = HiResRecorder(self.nema, device_id=device_id, start=start)
        self.plan_based = plan_based
        self.vision = vision
        self._sumo_det = None if vision is not None else _SumoDetectors(self.nema, step_s)
        if vision is not None:
            from signalsight.sim.vision_loop import detector_zones

            vision.sensor.add_zones(detector_zones(vision.measured, self.nema.detectors))
        self._max_dur: dict[str, float] = (
            _program_max_durations(sumo, prepared) if sumo_logic else {}
        )
        self._green_since: dict[str, float] = {}
        self._shown = ""
        lanes = {d.lane: d.phase for d in self.nema.detectors}
        self._lane_speed_ms = {lane: float(sumo.lane.getMaxSpeed(lane)) for lane in lanes}
        self._lane_length = {lane: float(sumo.lane.getLength(lane)) for lane in lanes}
        self.truth = ArrivalTruth(lanes) if truth else None
        self._lane_links = {
            lane: [i for i, ln in enumerate(prepared.junction.link_lanes) if ln == lane]
            for lane in lanes
        }

    def signal(self, t_s: float, links: str, termination: Termination | None = None) -> None:
        """The light shows ``links`` from ``t_s`` (``termination``: why a green ending now ended;
        for SUMO's logic it is read off its program)."""
        if links == self._shown:
            return
        if termination is None and self._max_dur and self._shown in self._max_dur:
            spent = t_s - self._green_since.get(self._shown, t_s)
            # SUMO switches on a step: within a step of maxDur is at the maximum
            at_max = spent >= self._max_dur[self._shown] - self.step_s - 1e-6
            termination = Termination.MAX_OUT if at_max else Termination.GAP_OUT
        self._green_since[links] = t_s
        self.recorder.signal(t_s, links, termination)
        self._shown = links
        if self.truth is not None:
            green = {
                lane: phase_colour(links, idx, self.nema.protected) == "G"
                for lane, idx in self._lane_links.items()
            }
            protected = self.nema.protected
            colours = {
                p: phase_colour(links, self.nema.phase_links(p), protected)
                for p in self.nema.phases
            }
            self.truth.signal(self.sumo, t_s, green, colours)

    def after_step(self, t_s: float) -> None:
        """The detectors' state at ``t_s`` (after SUMO's step), and the truth."""
        rec = self.recorder
        lanes = (
            _read_lanes(self.sumo, self._lane_length)
            if self._sumo_det is not None or self.truth is not None
            else {}
        )
        if self._sumo_det is not None:
            for t, channel, on in self._sumo_det.read(t_s, lanes):
                rec.detector(t, channel, on)
        elif self.vision is not None:
            for t, channel, on in self.vision.sensor.take_edges():
                rec.detector(t, channel, on)
        if self.truth is not None:
            self.truth.observe(t_s, lanes)

    def write(self, path: str | Path, end_s: float) -> Path:
        """The log at ``path``, and beside it its map (:func:`~signalsight.control.hires.
        sidecar_path`): the phases, the detector channels, their lanes' speed limits, and SUMO's
        truth of the measures."""
        self.recorder.finish(end_s)
        out = write_hires(path, self.recorder.frame())
        speeds = self._lane_speed_ms
        write_sidecar(
            out,
            self.nema,
            device_id=self.recorder.device_id,
            start=self.recorder.start,
            lane_speed_ms=speeds,
            source=f"signalsight simulation of {self.prepared.name}",
            truth=None if self.truth is None else self.truth.summary(),
        )
        return out


def _program_max_durations(sumo: ModuleType, prepared: Prepared) -> dict[str, float]:
    """SUMO's program (ours, :data:`~signalsight.sim.programs.PROGRAM_ID`): each green state's
    longest duration."""
    from signalsight.sim.programs import PROGRAM_ID

    out: dict[str, float] = {}
    for logic in sumo.trafficlight.getAllProgramLogics(prepared.tls_id):
        if logic.programID != PROGRAM_ID:
            continue
        for ph in logic.phases:
            if any(c in GREEN_CHARS for c in ph.state) and "y" not in ph.state:
                top = ph.maxDur if ph.maxDur > 0 else ph.duration
                out[ph.state] = max(out.get(ph.state, 0.0), float(top))
    return out
