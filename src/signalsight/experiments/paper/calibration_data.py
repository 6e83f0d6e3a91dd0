"""Calibration data from a file: (speed, density) observations read from a CSV and fitted with
Greenshields' line (:func:`~signalsight.traffic.greenshields.fit_greenshields`)."""

from __future__ import annotations

import csv
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from signalsight.traffic.greenshields import (
    GreenshieldsFit,
    density_from_spacing_veh_km,
    fit_greenshields,
)

__all__ = [
    "DENSITY_COLUMN",
    "SPACING_COLUMN",
    "SPEED_COLUMN",
    "Observations",
    "fit_csv",
    "load_observations_csv",
]

SPEED_COLUMN = "speed_kmh"
SPACING_COLUMN = "spacing_m"
DENSITY_COLUMN = "density_veh_km"


@dataclass(frozen=True, eq=False)
class Observations:
    """(speed, density) pairs ready to fit, and where they came from."""

    speed_kmh: NDArray[np.float64]
    density_veh_km: NDArray[np.float64]
    source: str

    def __len__(self) -> int:
        return int(self.speed_kmh.size)


def _parse_column(rows: list[dict[str, str]], column: str, path: Path) -> NDArray[np.float64]:
    values = np.empty(len(rows))
    for index, row in enumerate(rows):
        raw = (row.get(column) or "").strip()
        try:
            value = float(raw)
        except ValueError:
            value = math.nan
        if not math.isfinite(value):
            # line 1 is the header
            raise ValueError(
                f"{path}: expected a finite number in column {column!r} on line {index + 2}, "
                f"got {raw!r}"
            )
        values[index] = value
    return values


def load_observations_csv(path: Path | str) -> Observations:
    """Read (speed, density) observations from a CSV file with a header row.

    Columns: ``speed_kmh`` and either ``spacing_m`` (front to front, turned into density with
    ``k = 1000 / s``) or ``density_veh_km``; where both are given, ``spacing_m`` (the raw
    measurement) is used. Other columns are ignored.

    Args:
        path: the CSV file.

    Raises:
        ValueError: the file is missing or empty, a column is missing, a value is non-numeric,
            a speed is negative, or a spacing/density is not positive.

    >>> import tempfile, pathlib
    >>> p = pathlib.Path(tempfile.mkdtemp()) / "obs.csv"
    >>> _ = p.write_text("speed_kmh,spacing_m\\n60,50\\n30,14.286\\n")
    >>> load_observations_csv(p).density_veh_km.round(1).tolist()
    [20.0, 70.0]
    """
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"expected an existing CSV file, got {str(path)!r} (not found)")
    text = path.read_text(encoding="utf-8-sig")
    if not text.strip():
        raise ValueError(
            f"{path}: the file is empty: expected a header with {SPEED_COLUMN} and "
            f"{SPACING_COLUMN} or {DENSITY_COLUMN}, then one row per observation"
        )
    reader = csv.DictReader(text.splitlines())
    columns = [c.strip() for c in (reader.fieldnames or [])]
    reader.fieldnames = columns
    distance = next((c for c in (SPACING_COLUMN, DENSITY_COLUMN) if c in columns), None)
    missing = [SPEED_COLUMN] if SPEED_COLUMN not in columns else []
    if distance is None:
        missing.append(f"{SPACING_COLUMN} or {DENSITY_COLUMN}")
    if missing:
        raise ValueError(
            f"{path}: missing column(s) {' and '.join(missing)}: expected {SPEED_COLUMN} and "
            f"{SPACING_COLUMN} or {DENSITY_COLUMN}, got columns {columns}"
        )
    assert distance is not None  # for the type checker: missing would have been raised
    rows = [row for row in reader if any((v or "").strip() for v in row.values())]
    speed = _parse_column(rows, SPEED_COLUMN, path)
    negative = np.flatnonzero(speed < 0)
    if negative.size:
        raise ValueError(
            f"{path}: expected speeds >= 0 km/h, got {speed[negative[0]]:g} on line "
            f"{negative[0] + 2} ({negative.size} negative of {speed.size})"
        )
    values = _parse_column(rows, distance, path)
    bad = np.flatnonzero(values <= 0)
    if bad.size:
        raise ValueError(
            f"{path}: expected {distance} > 0, got {values[bad[0]]:g} on line {bad[0] + 2}"
        )
    density = density_from_spacing_veh_km(values) if distance == SPACING_COLUMN else values
    return Observations(speed_kmh=speed, density_veh_km=density, source=f"csv:{path}")


def fit_csv(path: Path | str) -> tuple[Observations, GreenshieldsFit]:
    """Load a CSV (see :func:`load_observations_csv`) and fit Greenshields' line to it.

    Raises:
        ValueError: any problem of the file, or a fit that is impossible or non-physical; the
            message names the file.
    """
    observations = load_observations_csv(path)
    try:
        fit = fit_greenshields(observations.speed_kmh, observations.density_veh_km)
    except ValueError as exc:
        raise ValueError(f"{path}: {exc}") from exc
    return observations, fit
