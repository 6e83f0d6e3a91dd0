"""The calibration cache: the fitted Greenshields model of our SUMO ring, keyed by what
determines it (vehicle type, sweep settings, seed, version), so that ``--qmax calibrated`` and
the smart controller use our map's capacity without re-running the sweep."""

from __future__ import annotations

import hashlib
import json
import logging
import os
import platform
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from signalsight import __version__
from signalsight.traffic.greenshields import GreenshieldsFit, fit_greenshields

__all__ = [
    "CACHE_ENV",
    "CACHE_FILE_NAME",
    "CalibrationRecord",
    "cache_file_path",
    "calibrated_qmax",
    "calibration_cache_key",
    "load_or_calibrate",
]

log = logging.getLogger(__name__)

CACHE_ENV = "SIGNALSIGHT_CACHE"  # a directory; the cache file inside it is calibration.json
CACHE_FILE_NAME = "calibration.json"


def cache_file_path() -> Path:
    """``$SIGNALSIGHT_CACHE/calibration.json``, else ``$XDG_CACHE_HOME/signalsight/...``, else
    ``~/.cache/signalsight/calibration.json``."""
    if os.environ.get(CACHE_ENV):
        return Path(os.environ[CACHE_ENV]).expanduser() / CACHE_FILE_NAME
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base).expanduser() / "signalsight" / CACHE_FILE_NAME


def calibration_cache_key(settings: Any, seed: int) -> str:
    """Hash of what determines the calibration: vehicle type, sweep settings, seed, version.

    Args:
        settings: a :class:`signalsight.sim.calibration.SweepSettings`.
        seed: the sweep's seed.
    """
    from signalsight.sim.scenario import VTYPE_XML

    payload = json.dumps(
        {"vtype": VTYPE_XML, "settings": settings.to_dict(), "seed": seed, "version": __version__},
        sort_keys=True,
    )
    return hashlib.sha256(payload.encode("utf-8")).hexdigest()[:16]


@dataclass(frozen=True)
class CalibrationRecord:
    """One calibration as kept in the cache: the fit and how it was made."""

    key: str
    fit: GreenshieldsFit
    seed: int
    settings: dict[str, Any]
    loop_length_m: float
    wall_s: float
    command: str
    versions: dict[str, str]
    created_utc: str
    extra: dict[str, Any] = field(default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        return {
            "key": self.key,
            "fit": self.fit.to_dict(),
            "seed": self.seed,
            "settings": self.settings,
            "loop_length_m": self.loop_length_m,
            "wall_s": self.wall_s,
            "command": self.command,
            "versions": self.versions,
            "created_utc": self.created_utc,
            **({"extra": self.extra} if self.extra else {}),
        }

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> CalibrationRecord:
        return cls(
            key=data["key"],
            fit=GreenshieldsFit(**data["fit"]),
            seed=int(data["seed"]),
            settings=dict(data["settings"]),
            loop_length_m=float(data["loop_length_m"]),
            wall_s=float(data["wall_s"]),
            command=str(data["command"]),
            versions=dict(data["versions"]),
            created_utc=str(data["created_utc"]),
            extra=dict(data.get("extra", {})),
        )


def _versions() -> dict[str, str]:
    from signalsight.provenance import package_versions

    versions = {k: v or "unknown" for k, v in package_versions().items()}
    versions["python"] = platform.python_version()
    return versions


def _read_cache(path: Path) -> dict[str, Any]:
    if not path.is_file():
        return {}
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
        entries = data["entries"]
        if not isinstance(entries, dict):
            raise TypeError("entries is not an object")
        return entries
    except (OSError, ValueError, KeyError, TypeError) as exc:
        log.warning("ignoring unreadable calibration cache %s (%s)", path, exc)
        return {}


def _write_cache(path: Path, record: CalibrationRecord) -> None:
    entries = _read_cache(path)
    entries[record.key] = record.to_dict()
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    tmp.write_text(json.dumps({"entries": entries}, indent=2) + "\n", encoding="utf-8")
    tmp.replace(path)  # atomic: a concurrent reader sees the old or the new file, never half


def load_or_calibrate(
    settings: Any = None,
    *,
    seed: int = 0,
    cache_file: Path | None = None,
    progress: Any = None,
    refresh: bool = False,
) -> tuple[CalibrationRecord, Any]:
    """The calibrated fit for these settings: from the cache, or from a fresh SUMO sweep.

    Args:
        settings: :class:`signalsight.sim.calibration.SweepSettings`; defaults when omitted.
        seed: the sweep's seed.
        cache_file: the cache; :func:`cache_file_path` when omitted.
        progress: ``progress(done, total)`` for the sweep.
        refresh: run the sweep even when the cache has the result.

    Returns:
        ``(record, samples)``; ``samples`` is ``None`` when the record came from the cache.

    Raises:
        RuntimeError: SUMO or libsumo is missing, or the sweep fails.
        ValueError: the sweep's data gives an impossible or non-physical fit.
    """
    from signalsight.sim.calibration import SweepSettings, run_calibration_sweep

    settings = settings or SweepSettings()
    path = cache_file or cache_file_path()
    key = calibration_cache_key(settings, seed)
    if not refresh:
        cached = _read_cache(path).get(key)
        if cached is not None:
            try:
                return CalibrationRecord.from_dict(cached), None
            except (KeyError, TypeError, ValueError) as exc:
                log.warning("recomputing calibration: cache entry %s unreadable (%s)", key, exc)
    samples = run_calibration_sweep(settings, seed=seed, progress=progress)
    fit = fit_greenshields(samples.speed_kmh, samples.density_veh_km)
    record = CalibrationRecord(
        key=key,
        fit=fit,
        seed=seed,
        settings=settings.to_dict(),
        loop_length_m=samples.loop_length_m,
        wall_s=round(samples.wall_s, 3),
        command=" ".join([Path(sys.argv[0]).name, *sys.argv[1:]]),
        versions=_versions(),
        created_utc=time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
    )
    _write_cache(path, record)
    return record, samples


def calibrated_qmax(
    settings: Any = None,
    *,
    seed: int = 0,
    cache_file: Path | None = None,
    progress: Any = None,
) -> float:
    """Our map's maximum flow, veh/h: the cached calibration, or a fresh sweep (about 10 s)."""
    record, _ = load_or_calibrate(settings, seed=seed, cache_file=cache_file, progress=progress)
    return record.fit.q_max_veh_h
