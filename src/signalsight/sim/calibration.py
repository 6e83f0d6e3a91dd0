"""Speed-spacing data from SUMO for the Greenshields calibration (the paper's Sec. III-B data).

The paper measures its drivers on its own track before fitting Greenshields' line; we measure the
SUMO drivers of our replica the same way: one ring, a sweep of vehicle amounts from free flow to
near jam, and for each vehicle at each sampling instant its speed and its front-to-front spacing to
its leader (SUMO's leader gap plus the type's ``minGap`` and ``length``).

Why a ring of its own, not the two-ring map with its signal held green: the Greenshields relation is
a property of the *link* (its drivers, speed limit, lane), and the calibration must not carry the
junction with it. A single uninterrupted one-lane loop with the left ring's geometry (a 760 m
square, about 3.05 km of lane with the corner junction lanes) and the experiments' exact vehicle
type (:data:`signalsight.sim.scenario.VTYPE_XML`) needs no signal program to override, has no cross
traffic or junction priority to slow anyone, and each run is one closed system whose mean density is
exactly the number of vehicles over the loop length.

What the data looks like. SUMO's Krauss model with ``sigma = 0`` has the triangular equilibrium
``v = min(v_max, (s - length - minGap) / tau)``, and it is string-stable: any spread in the
initial spacings relaxes within seconds in congestion, so a plain ring gives one point per amount.
Two seeded perturbations make it a cloud, as real measurements are:

* positions are jittered around even placement (a fraction of the free gap, so nobody starts
  overlapping), and every vehicle departs at the equilibrium speed of the ring's *mean* spacing, so
  those too close brake and those too far accelerate;
* every few seconds one random vehicle brakes briefly (TraCI ``slowDown``) and then drives on;
  the stop-and-go wave it sends backwards fills the space around the equilibrium curve with
  decelerating and accelerating states, as on a real road.

To keep every density level equally weighted in the fit (a near-jam ring holds 25 times the vehicles
of a free-flow ring) at most ``points_per_amount`` samples are kept from each run, drawn with the
seed.
"""

from __future__ import annotations

import random
import tempfile
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from signalsight.sim.calibration_ring import CalibrationRing, build_calibration_ring
from signalsight.sim.network import SPEED_LIMIT_MS, sumo_binary
from signalsight.sim.scenario import (
    VEHICLE_LENGTH_M,
    VEHICLE_MIN_GAP_M,
    VEHICLE_TYPE_ID,
    VTYPE_XML,
    laps_needed,
)

__all__ = [
    "DEFAULT_AMOUNTS",
    "CalibrationRing",
    "CalibrationSamples",
    "SweepSettings",
    "build_calibration_ring",
    "run_calibration_sweep",
]

# Even steps of 25 vehicles on the ~3.05 km loop: 4.9 veh/km (free flow) to 128 veh/km, i.e. up to
# 0.91 of the jam density 1000 / (length + minGap) = 140 veh/km.
DEFAULT_AMOUNTS: tuple[int, ...] = tuple(range(15, 391, 25))

ProgressCallback = Callable[[int, int], None]

_TAU_S = 1.0  # VTYPE_XML tau: the desired time headway of the Krauss drivers


@dataclass(frozen=True)
class SweepSettings:
    """How the calibration sweep is run. Everything here enters the calibration cache key.

    Attributes:
        amounts: vehicles on the ring, one simulation each, from free flow to near jam.
        warmup_s: simulated time before sampling starts (insertion transients are dropped).
        duration_s: simulated sampling time after the warm-up.
        sample_every_s: interval between samples of every vehicle.
        step_length_s: SUMO step length (the experiments' 0.2 s).
        position_jitter: half-width of the uniform jitter of the start positions, as a fraction of
            the free gap ``spacing - length - minGap`` at even placement (0 = even placement).
        disturbance_every_s: interval between braking disturbances (0 = none).
        disturbance_speed_factor: the disturbed vehicle slows to a fraction of its speed drawn
            uniformly from [this, 1)...
        disturbance_duration_s: ...over this many seconds, then drives on (Krauss again).
        points_per_amount: at most this many samples are kept from each run.
        ring_side_m: side of the square loop (the left ring's 760 m).
    """

    amounts: tuple[int, ...] = DEFAULT_AMOUNTS
    warmup_s: float = 10.0
    duration_s: float = 120.0
    sample_every_s: float = 1.0
    step_length_s: float = 0.2
    position_jitter: float = 0.9
    disturbance_every_s: float = 4.0
    disturbance_speed_factor: float = 0.5
    disturbance_duration_s: float = 2.0
    points_per_amount: int = 2000
    ring_side_m: float = 760.0

    def __post_init__(self) -> None:
        if not self.amounts:
            raise ValueError("amounts must list at least one vehicle amount, got none")
        for amount in self.amounts:
            if not isinstance(amount, int) or isinstance(amount, bool) or amount < 2:
                raise ValueError(
                    f"each vehicle amount must be an integer >= 2 (a vehicle needs a leader), "
                    f"got {amount!r}"
                )
        positive = {
            "duration_s": self.duration_s,
            "sample_every_s": self.sample_every_s,
            "step_length_s": self.step_length_s,
            "ring_side_m": self.ring_side_m,
            "points_per_amount": self.points_per_amount,
            "disturbance_duration_s": self.disturbance_duration_s,
        }
        for name, value in positive.items():
            if not value > 0:
                raise ValueError(f"{name} must be > 0, got {value}")
        for name, value in (
            ("warmup_s", self.warmup_s),
            ("disturbance_every_s", self.disturbance_every_s),
        ):
            if not value >= 0:
                raise ValueError(f"{name} must be >= 0, got {value}")
        if not 0 <= self.position_jitter < 1:
            raise ValueError(f"position_jitter must be in [0, 1), got {self.position_jitter}")
        if not 0 <= self.disturbance_speed_factor <= 1:
            raise ValueError(
                f"disturbance_speed_factor must be in [0, 1], got {self.disturbance_speed_factor}"
            )
        if self.sample_every_s < self.step_length_s:
            raise ValueError(
                f"sample_every_s must be >= step_length_s ({self.step_length_s} s), "
                f"got {self.sample_every_s}"
            )

    def to_dict(self) -> dict[str, object]:
        """Plain JSON-ready fields (amounts as a list)."""
        data = asdict(self)
        data["amounts"] = list(self.amounts)
        return data


@dataclass(frozen=True, eq=False)
class CalibrationSamples:
    """Per-vehicle observations from the sweep, one entry per (vehicle, instant) kept.

    Attributes:
        speed_kmh: the vehicle's speed.
        spacing_m: front-to-front distance to its leader (gap + minGap + length).
        amount: vehicles on the ring in the run the sample comes from.
        loop_length_m: lane length of one lap.
        settings: the sweep settings.
        seed: the seed of SUMO and of the perturbations.
        wall_s: wall-clock time of the whole sweep.
    """

    speed_kmh: NDArray[np.float64]
    spacing_m: NDArray[np.float64]
    amount: NDArray[np.int64]
    loop_length_m: float
    settings: SweepSettings = field(default_factory=SweepSettings)
    seed: int = 0
    wall_s: float = 0.0

    @property
    def density_veh_km(self) -> NDArray[np.float64]:
        """Local density ``1000 / spacing``, veh/km."""
        return 1000.0 / self.spacing_m

    def __len__(self) -> int:
        return int(self.speed_kmh.size)


def _equilibrium_speed_ms(spacing_m: float) -> float:
    """Krauss (sigma = 0) steady state: ``min(v_max, (s - length - minGap) / tau)``."""
    free_gap_m = spacing_m - VEHICLE_LENGTH_M - VEHICLE_MIN_GAP_M
    return min(SPEED_LIMIT_MS, max(0.0, free_gap_m / _TAU_S))


def _write_routes(
    ring: CalibrationRing, amount: int, settings: SweepSettings, rng: random.Random, path: Path
) -> None:
    # Positions are counted along the edges only, so no vehicle starts inside a corner junction.
    road_m = sum(ring.edge_lengths_m)
    spacing_m = ring.loop_length_m / amount
    free_gap_m = max(0.0, spacing_m - VEHICLE_LENGTH_M - VEHICLE_MIN_GAP_M)
    jitter_m = settings.position_jitter * free_gap_m / 2
    # jitter_m < free gap / 2, so neighbours moved towards each other still keep a positive gap
    depart_speed_ms = _equilibrium_speed_ms(spacing_m)
    starts = np.concatenate(([0.0], np.cumsum(ring.edge_lengths_m)[:-1]))
    laps = laps_needed(settings.warmup_s + settings.duration_s, ring.loop_length_m, SPEED_LIMIT_MS)
    lines = ["<routes>", f"  {VTYPE_XML}"]
    for k in range(amount):
        s = ((k + 0.5) * road_m / amount + rng.uniform(-jitter_m, jitter_m)) % road_m
        e = int(np.searchsorted(starts, s, side="right") - 1)
        pos_m = min(max(s - starts[e], VEHICLE_LENGTH_M), ring.edge_lengths_m[e])
        route = (ring.edges[e:] + ring.edges[:e]) * laps
        # insertionChecks="none": on a closed ring every vehicle has a not-yet-inserted leader at
        # t = 0, and SUMO's default checks would refuse most of them at high density
        lines.append(
            f'  <vehicle id="c{k:04d}" type="{VEHICLE_TYPE_ID}" depart="0" departLane="0" '
            f'departPos="{pos_m:.3f}" departSpeed="{depart_speed_ms:.4f}" insertionChecks="none">'
        )
        lines.append(f'    <route edges="{" ".join(route)}"/>')
        lines.append("  </vehicle>")
    lines.append("</routes>")
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")


def _import_libsumo() -> Any:
    try:
        import libsumo
    except ImportError as exc:  # pragma: no cover - depends on the environment
        raise RuntimeError(f"libsumo is not importable: {exc}; pip install libsumo") from exc
    return libsumo


def _run_one(
    libsumo: Any,
    ring: CalibrationRing,
    routes: Path,
    amount: int,
    settings: SweepSettings,
    seed: int,
    rng: random.Random,
    tick: Callable[[int], None],
) -> tuple[list[float], list[float]]:
    steps = round((settings.warmup_s + settings.duration_s) / settings.step_length_s)
    warmup_steps = round(settings.warmup_s / settings.step_length_s)
    sample_steps = max(1, round(settings.sample_every_s / settings.step_length_s))
    disturb_steps = (
        round(settings.disturbance_every_s / settings.step_length_s)
        if settings.disturbance_every_s > 0
        else 0
    )
    release_steps = max(1, round(settings.disturbance_duration_s / settings.step_length_s))
    lookahead_m = ring.loop_length_m
    sumo_cmd = [
        sumo_binary("sumo"),
        "-n", str(ring.net_file),
        "-r", str(routes),
        "--step-length", str(settings.step_length_s),
        "--no-step-log", "true",
        "--no-warnings", "true",
        "--time-to-teleport", "-1",
        "--collision.action", "warn",
        "--seed", str(seed),
    ]  # fmt: skip
    libsumo.start(sumo_cmd)
    speeds_ms: list[float] = []
    gaps_m: list[float] = []
    released: dict[int, list[str]] = {}
    try:
        for step in range(1, steps + 1):
            libsumo.simulationStep()
            for vid in released.pop(step, ()):
                libsumo.vehicle.setSpeed(vid, -1)  # back to the car-following model
            ids = libsumo.vehicle.getIDList()
            if step == 1 and len(ids) != amount:
                raise RuntimeError(
                    f"calibration ring: expected all {amount} vehicles inserted, got {len(ids)}"
                )
            if disturb_steps and step % disturb_steps == 0:
                vid = ids[rng.randrange(len(ids))]
                speed = libsumo.vehicle.getSpeed(vid)
                duration_s = release_steps * settings.step_length_s
                # a random depth, or every event would hit the same speeds at the sampling instants
                factor = rng.uniform(settings.disturbance_speed_factor, 1.0)
                libsumo.vehicle.slowDown(vid, speed * factor, duration_s)
                released.setdefault(step + release_steps, []).append(vid)
            if step > warmup_steps and (step - warmup_steps) % sample_steps == 0:
                for vid in ids:
                    leader = libsumo.vehicle.getLeader(vid, lookahead_m)
                    if not leader or not leader[0]:
                        continue
                    speeds_ms.append(libsumo.vehicle.getSpeed(vid))
                    gaps_m.append(leader[1])
            tick(1)
    finally:
        libsumo.close()
    return speeds_ms, gaps_m


def run_calibration_sweep(
    settings: SweepSettings | None = None,
    *,
    seed: int = 0,
    progress: ProgressCallback | None = None,
    workdir: Path | None = None,
) -> CalibrationSamples:
    """Run the ring once per vehicle amount and collect speed and spacing samples.

    Args:
        settings: the sweep; :class:`SweepSettings` defaults when omitted.
        seed: seeds SUMO and the jitter, the disturbances and the subsampling.
        progress: called as ``progress(done, total)`` in simulation steps, all runs together.
        workdir: where the net and routes are written; a temporary folder when omitted.

    Returns:
        The samples, at most ``points_per_amount`` per run.

    Raises:
        ValueError: an amount does not fit on the loop.
        RuntimeError: SUMO or libsumo is missing, or a run fails.
    """
    settings = settings or SweepSettings()
    libsumo = _import_libsumo()
    t0 = time.perf_counter()
    with tempfile.TemporaryDirectory(prefix="signalsight-calib-") as tmp:
        directory = Path(workdir) if workdir is not None else Path(tmp)
        ring = build_calibration_ring(directory, settings.ring_side_m)
        too_many = [a for a in settings.amounts if a > ring.jam_capacity_veh]
        if too_many:
            raise ValueError(
                f"vehicle amounts must fit on the {ring.loop_length_m:.0f} m loop "
                f"(at most {ring.jam_capacity_veh}), got {too_many}"
            )
        steps_per_run = round((settings.warmup_s + settings.duration_s) / settings.step_length_s)
        total = steps_per_run * len(settings.amounts)
        done = 0

        def tick(n: int) -> None:
            nonlocal done
            done += n
            if progress is not None and (done % 25 == 0 or done == total):
                progress(done, total)

        rng = random.Random(seed)
        pick = np.random.default_rng(seed)
        speed_parts, spacing_parts, amount_parts = [], [], []
        for index, amount in enumerate(settings.amounts):
            routes = directory / f"calib_{amount}.rou.xml"
            _write_routes(ring, amount, settings, rng, routes)
            speeds_ms, gaps_m = _run_one(
                libsumo, ring, routes, amount, settings, seed + index, rng, tick
            )
            speed = np.asarray(speeds_ms) * 3.6
            # getLeader's gap runs from this vehicle's front + minGap to the leader's back
            spacing = np.asarray(gaps_m) + VEHICLE_MIN_GAP_M + VEHICLE_LENGTH_M
            if speed.size > settings.points_per_amount:
                keep = np.sort(pick.choice(speed.size, settings.points_per_amount, replace=False))
                speed, spacing = speed[keep], spacing[keep]
            speed_parts.append(speed)
            spacing_parts.append(spacing)
            amount_parts.append(np.full(speed.size, amount, dtype=np.int64))
    return CalibrationSamples(
        speed_kmh=np.concatenate(speed_parts),
        spacing_m=np.concatenate(spacing_parts),
        amount=np.concatenate(amount_parts),
        loop_length_m=ring.loop_length_m,
        settings=settings,
        seed=seed,
        wall_s=time.perf_counter() - t0,
    )
