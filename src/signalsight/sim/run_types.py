"""What a run is configured with and what it returns: :class:`RunConfig`, :class:`RunResult`."""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field
from enum import StrEnum
from typing import Any

from signalsight.control.timing import TimingRules
from signalsight.sim.controllers import get_controller
from signalsight.sim.metrics import RunMetrics
from signalsight.sim.rulesets import get_rule_set
from signalsight.sim.scenario import DRIVERS, VEHICLE_MIXES
from signalsight.sim.trips import TripMetrics
from signalsight.traffic.webster import flow_ratio
from signalsight.vision.sensor import VisionConfig

__all__ = ["SENSORS", "RunConfig", "RunResult", "SensorKind"]


class SensorKind(StrEnum):
    """What a controller reads: SUMO's ground truth, or the cameras through the vision pipeline."""

    TRUTH = "truth"
    VISION = "vision"


SENSORS = tuple(s.value for s in SensorKind)


@dataclass(frozen=True)
class RunConfig:
    """Everything a run depends on besides the scenario.

    Attributes:
        controller: a name of :data:`~signalsight.sim.controllers.CONTROLLERS` (``fixed``,
            ``smart``, ``actuated`` ...).
        duration_s: simulated time on the rings (the same for every controller of a group); a
            net's period is its scenario's ``begin_s`` .. ``end_s``.
        step_s: SUMO step and control tick (0.2 s = the paper's 5 frames/s).
        seed: SUMO's seed and the phase of the even vehicle placement.
        fixed_greens_s: the fixed-time greens (and the smart controller's initial ones); ``None``
            takes the scenario's (rings: Webster's original formula from design flows; nets:
            the traffic light's program).
        qmax_veh_h: maximum (saturation) flow of one lane in every flow ratio.
        qmax_source: where ``qmax_veh_h`` came from (``paper``, ``calibrated``, ``user``,
            ``default``).
        formula: the smart controller's cycle formula (``paper`` or ``webster``).
        sensor: what the controller reads: ``"truth"`` (SUMO) or ``"vision"`` (rendered cameras
            → detector → tracker → two-sector counter). Fixed-time control reads nothing; with
            ``vision`` the cameras still run and their counting accuracy is reported.
        vision: the cameras and pipeline of the vision sensor.
        video_dir: with the vision sensor, write one annotated video per camera here.
        rules: amber, all-red and green bounds (a net's amber and all-red minima come from
            ``min_amber_s`` / ``min_all_red_s`` instead).
        event_log: a JSON-lines file to append the run's events to (plans, counts, faults,
            guard refusals); ``None`` for none.
        drivers: the rings' drivers: ``paper`` (identical) or ``sumo`` (SUMO's random ones).
        vehicle_mix: the rings' vehicle classes (:data:`~signalsight.sim.scenario.VEHICLE_MIXES`):
            ``cars`` (the paper's) or ``urban`` (vans, trucks, buses and motorbikes too).
        controller_options: the controller's own options as pairs (``max_gap_s`` ...).
        min_amber_s: a net's shortest amber (a program's shorter one is lengthened).
        min_all_red_s: a net's shortest all-red.
        check_tls: have SUMO record the signal states it displayed (``SaveTLSStates``) and, after
            the run, check them independently of the guard and against the guard's log
            (:mod:`signalsight.sim.tls_check`; the outcome is :attr:`RunResult.tls_check`).
        tls_states: where SUMO writes that record (implies ``check_tls``); ``None`` with
            ``check_tls``: a file in the run's work folder.
        hires_log: write the run's hi-res event log (Indiana enumerations, ``.csv`` or
            ``.parquet``) here, with SUMO's arrival truth in :attr:`RunResult.hires`; ``None``
            for none.
        rule_set: whose conventions the run follows (:mod:`signalsight.sim.rulesets`):
            ``paper`` (ours) or ``resco`` (the RESCO benchmark's: 1 s step, decisions every
            10 s, 3 s yellow, no teleporting; SUMO junctions and the truth sensor only). A rule
            set that fixes the step replaces ``step_s``.
    """

    controller: str = "fixed"
    duration_s: float = 900.0
    step_s: float = 0.2
    seed: int = 0
    fixed_greens_s: tuple[float, ...] | None = None
    qmax_veh_h: float = 1679.0
    qmax_source: str = "paper"
    formula: str = "paper"
    sensor: str = "truth"
    vision: VisionConfig = field(default_factory=VisionConfig)
    rules: TimingRules = field(default_factory=TimingRules)
    event_log: str | None = None
    video_dir: str | None = None
    drivers: str = "paper"
    vehicle_mix: str = "cars"
    controller_options: tuple[tuple[str, object], ...] = ()
    min_amber_s: float = 3.0
    min_all_red_s: float = 0.0
    check_tls: bool = False
    tls_states: str | None = None
    hires_log: str | None = None
    rule_set: str = "paper"

    def __post_init__(self) -> None:
        spec = get_controller(self.controller)
        rs = get_rule_set(self.rule_set)
        if rs.step_s is not None:
            object.__setattr__(self, "step_s", rs.step_s)
        if rs.name == "resco" and self.sensor == SensorKind.VISION:
            raise ValueError(
                "--rules resco steps SUMO at 1 s, as RESCO does, and the cameras need 0.2 s "
                "(5 frames/s): use --sensor truth with it"
            )
        if self.sensor not in SENSORS:
            raise ValueError(f"sensor must be one of {SENSORS}, got {self.sensor!r}")
        if self.sensor == SensorKind.VISION and spec.camera_input is None:
            raise ValueError(
                f"controller {self.controller!r} runs SUMO's logic on SUMO's own detectors and "
                "cannot take camera input: use --sensor truth"
            )
        if not (math.isfinite(self.duration_s) and self.duration_s > 0):
            raise ValueError(f"duration must be > 0 s, got {self.duration_s}")
        if not 0 < self.step_s <= 1.0:
            raise ValueError(f"step must be in (0, 1] s, got {self.step_s}")
        if self.vehicle_mix not in VEHICLE_MIXES:
            raise ValueError(
                f"vehicle mix must be one of {', '.join(VEHICLE_MIXES)}, got {self.vehicle_mix!r}"
            )
        if self.drivers not in DRIVERS:
            raise ValueError(f"--drivers must be one of {', '.join(DRIVERS)}, got {self.drivers!r}")
        if not (math.isfinite(self.min_amber_s) and self.min_amber_s > 0):
            raise ValueError(f"--min-amber must be > 0 s, got {self.min_amber_s}")
        if not (math.isfinite(self.min_all_red_s) and self.min_all_red_s >= 0):
            raise ValueError(f"--min-all-red must be >= 0 s, got {self.min_all_red_s}")
        flow_ratio(0.0, self.qmax_veh_h)
        spec.check_options(dict(self.controller_options))
        if spec.sumo_logic is not None:
            spec.params(dict(self.controller_options))  # validates the values too
        if self.hires_log is not None and not str(self.hires_log).lower().endswith(
            (".csv", ".parquet")
        ):
            raise ValueError(
                f"--hires-log must name a .csv or .parquet file, got {self.hires_log!r}"
            )
        if self.hires_log is not None and str(self.hires_log).lower().endswith(".parquet"):
            import importlib.util

            if importlib.util.find_spec("pyarrow") is None:  # say so before the run, not after
                raise ValueError(
                    "--hires-log *.parquet needs pyarrow: pip install 'signalsight[atspm]', "
                    "or name a .csv"
                )


@dataclass(frozen=True)
class RunResult:
    """One run: what was simulated, how the signal ran, and the metrics.

    ``tls_check`` (with ``RunConfig.check_tls``): the independent check of the states SUMO
    displayed — ``n_states`` checked, ``n_problems`` and the first ``problems``,
    ``agrees_with_guard``, ``n_disagreements`` and the first ``disagreements`` (``None``: the
    guard kept no log), ``record`` (SUMO's file).
    """

    label: str
    config: RunConfig
    greens_s: tuple[float, ...]
    metrics: RunMetrics | TripMetrics
    cycles: list[dict[str, Any]]
    plans: list[dict[str, Any]]
    transitions: list[tuple[float, int, str]]
    wall_s: float
    guard_violations: int = 0
    service_overrides: int = 0
    guard_refusals: list[dict[str, Any]] = field(default_factory=list)
    vision: dict[str, Any] | None = None
    left: int | None = None
    right: int | None = None
    junction: dict[str, Any] = field(default_factory=dict)
    controller_params: dict[str, Any] = field(default_factory=dict)
    period_s: tuple[float, float] = (0.0, 0.0)
    tls_check: dict[str, Any] | None = None
    hires: dict[str, Any] | None = None

    @property
    def counting_accuracy(self) -> float | None:
        """The vision sensor's counting accuracy over all lanes (``None`` without vision)."""
        return None if self.vision is None else self.vision["counting_accuracy"]

    @property
    def mean_cycle_s(self) -> float | None:
        cycles = [c["cycle_s"] for c in self.cycles]
        return sum(cycles) / len(cycles) if cycles else None

    def to_dict(self) -> dict[str, Any]:
        cfg = asdict(self.config)
        return {
            "left": self.left,
            "right": self.right,
            "group": self.label,
            "controller": self.config.controller,
            "sensor": self.config.sensor,
            "seed": self.config.seed,
            "duration_s": self.config.duration_s,
            "qmax_veh_h": self.config.qmax_veh_h,
            "initial_greens_s": list(self.greens_s),
            **self.metrics.to_dict(),
            "mean_cycle_s": self.mean_cycle_s,
            "n_cycles": len(self.cycles),
            "guard_violations": self.guard_violations,
            "service_overrides": self.service_overrides,
            "counting_accuracy": self.counting_accuracy,
            "vision": self.vision,
            "wall_s": self.wall_s,
            "tls_check": self.tls_check,
            "hires": self.hires,
            "config": cfg,
        }
