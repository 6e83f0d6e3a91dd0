"""The Greenshields calibration as an experiment: data in, fit, figures, the cached q_max out.

The paper (Sec. III-B) calibrates its own map: speed and spacing data from its track, a fitted
Greenshields speed-density line (its Fig. 3), the derived flow-density parabola (its Fig. 4) and
that parabola's peak, 1679 veh/h, as the maximum flow of every Webster flow ratio. Here the data
comes either from our SUMO replica (:func:`signalsight.sim.calibration.run_calibration_sweep`) or
from a CSV file (:mod:`.calibration_data`), and the result is kept in a small JSON cache
(:mod:`.calibration_cache`) so that ``reproduce --qmax calibrated`` and the smart controller use
*our* map's capacity without re-running the sweep. The figures are :mod:`.calibration_figures`.

``--qmax`` choices (:func:`~signalsight.experiments.paper.qmax.resolve_qmax`): ``paper`` (1679
veh/h,
the paper's VTD map), ``calibrated`` (ours, from the cache or a fresh sweep with the default
settings) or a number.

:func:`calibrate_from_options` is what ``signalsight calibrate`` runs.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from signalsight.experiments.paper.calibration_cache import (
    CACHE_ENV,
    CACHE_FILE_NAME,
    CalibrationRecord,
    _read_cache,
    _write_cache,
    cache_file_path,
    calibrated_qmax,
    calibration_cache_key,
    load_or_calibrate,
)
from signalsight.experiments.paper.calibration_data import (
    DENSITY_COLUMN,
    SPACING_COLUMN,
    SPEED_COLUMN,
    Observations,
    fit_csv,
    load_observations_csv,
)
from signalsight.experiments.paper.calibration_figures import (
    FLOW_DENSITY_PNG,
    SPEED_DENSITY_PNG,
    write_figures,
)
from signalsight.experiments.paper.qmax import QmaxChoice, paper_qmax_veh_h, resolve_qmax
from signalsight.traffic.greenshields import GreenshieldsFit

__all__ = [
    "CACHE_ENV",
    "CACHE_FILE_NAME",
    "DENSITY_COLUMN",
    "FLOW_DENSITY_PNG",
    "SPACING_COLUMN",
    "SPEED_COLUMN",
    "SPEED_DENSITY_PNG",
    "Calibration",
    "CalibrationRecord",
    "Observations",
    "QmaxChoice",
    "_read_cache",
    "_write_cache",
    "cache_file_path",
    "calibrate_from_options",
    "calibrated_qmax",
    "calibration_cache_key",
    "fit_csv",
    "load_observations_csv",
    "load_or_calibrate",
    "paper_qmax_veh_h",
    "resolve_qmax",
    "write_figures",
]


@dataclass(frozen=True)
class Calibration:
    """One ``calibrate`` run: the fit, its source, the figures, and for a SUMO sweep the cache
    record and file."""

    fit: GreenshieldsFit
    source: str
    figures: tuple[Path, Path]
    record: CalibrationRecord | None = None
    cache_file: Path | None = None

    def to_dict(self) -> dict[str, Any]:
        """What ``calibrate --json`` prints."""
        payload: dict[str, Any] = {
            **self.fit.to_dict(),
            "paper_q_max_veh_h": paper_qmax_veh_h(),
            "source": self.source,
            "figures": [str(p) for p in self.figures],
        }
        if self.record is not None:
            payload |= {
                "seed": self.record.seed,
                "wall_s": self.record.wall_s,
                "loop_length_m": self.record.loop_length_m,
                "cache_file": str(self.cache_file),
                "cache_key": self.record.key,
            }
        return payload


def calibrate_from_options(
    csv_file: Path | None,
    out: Path,
    *,
    seed: int = 0,
    amounts: tuple[int, ...] | None = None,
    duration: float | None = None,
    progress: Callable[[int, int], None] | None = None,
) -> Calibration:
    """Fit ``csv_file``, or run a fresh SUMO ring sweep (``amounts``, ``duration`` per amount;
    the fit stored in the cache, where ``--qmax calibrated`` finds it), and draw the figures
    into ``out``. ``progress(done, total)`` follows the sweep.

    Raises:
        ValueError: sweep options with a CSV, bad amounts, a bad file or an impossible fit.
        RuntimeError: SUMO or libsumo is missing, or the sweep fails.
    """
    if csv_file is not None:
        if amounts is not None or duration is not None:
            raise ValueError("--amounts and --duration set the SUMO sweep, got them with --csv")
        observations, fit = fit_csv(csv_file)
        figures = write_figures(observations, fit, out)
        return Calibration(fit, f"CSV {csv_file}", figures)
    from signalsight.sim.calibration import SweepSettings

    options: dict[str, Any] = {}
    if amounts is not None:
        options["amounts"] = amounts
    if duration is not None:
        options["duration_s"] = duration
    settings = SweepSettings(**options)
    cache_path = cache_file_path()
    # always a fresh sweep: the figures need the samples, and the cache keeps only fits
    record, samples = load_or_calibrate(
        settings, seed=seed, cache_file=cache_path, progress=progress, refresh=True
    )
    observations = Observations(samples.speed_kmh, samples.density_veh_km, "sumo")
    figures = write_figures(observations, record.fit, out)
    source = f"SUMO ring, {len(settings.amounts)} amounts, seed {seed}"
    return Calibration(record.fit, source, figures, record, cache_path)
