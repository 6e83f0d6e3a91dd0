"""The Greenshields calibration as an experiment: data in, fit, figures, the cached q_max out.

The paper (Sec. III-B) calibrates its own map: speed and spacing data from its track, a fitted
Greenshields speed-density line (its Fig. 3), the derived flow-density parabola (its Fig. 4) and
that parabola's peak, 1679 veh/h, as the maximum flow of every Webster flow ratio. Here the data
comes either from our SUMO replica (:func:`signalsight.sim.calibration.run_calibration_sweep`) or
from a CSV file, and the result is kept in a small JSON cache so that ``reproduce --qmax
calibrated`` and the smart controller use *our* map's capacity without re-running the sweep.

``--qmax`` choices (:func:`resolve_qmax`): ``paper`` (1679 veh/h, the paper's VTD map),
``calibrated`` (ours, from the cache or a fresh sweep with the default settings) or a number.
"""

from __future__ import annotations

import csv
import hashlib
import json
import logging
import math
import os
import platform
import sys
import time
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Annotated, Any

import numpy as np
import typer
from numpy.typing import NDArray

from signalsight import __version__
from signalsight.traffic.greenshields import (
    GreenshieldsFit,
    density_from_spacing_veh_km,
    fit_greenshields,
)

__all__ = [
    "CACHE_ENV",
    "CalibrationRecord",
    "Observations",
    "QmaxChoice",
    "cache_file_path",
    "calibrate_command",
    "calibrated_qmax",
    "calibration_cache_key",
    "fit_csv",
    "load_observations_csv",
    "load_or_calibrate",
    "paper_qmax_veh_h",
    "resolve_qmax",
    "write_figures",
]

log = logging.getLogger(__name__)

CACHE_ENV = "SIGNALSIGHT_CACHE"  # a directory; the cache file inside it is calibration.json
CACHE_FILE_NAME = "calibration.json"
SPEED_COLUMN = "speed_kmh"
SPACING_COLUMN = "spacing_m"
DENSITY_COLUMN = "density_veh_km"
SPEED_DENSITY_PNG = "speed_density.png"
FLOW_DENSITY_PNG = "flow_density.png"


# --- the paper's number ------------------------------------------------------------------------


def paper_qmax_veh_h() -> float:
    """The paper's maximum flow on its own VTD map (Sec. III-B), from ``paper_tables.json``.

    >>> paper_qmax_veh_h()
    1679.0
    """
    text = (
        resources.files("signalsight.experiments")
        .joinpath("paper_tables.json")
        .read_text(encoding="utf-8")
    )
    return float(json.loads(text)["constants"]["max_flow_veh_h"])


# --- data from a file --------------------------------------------------------------------------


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


# --- figures -----------------------------------------------------------------------------------


def write_figures(
    observations: Observations,
    fit: GreenshieldsFit,
    out_dir: Path | str,
    *,
    reference_qmax_veh_h: float | None = None,
) -> tuple[Path, Path]:
    """Draw the paper's Figs. 3-4 for our data: speed-density with the fitted line, flow-density
    with the derived parabola, ``q_max`` and ``k_c`` marked, and the paper's 1679 veh/h beside it.

    Args:
        observations: the data points.
        fit: the fitted model.
        out_dir: folder for ``speed_density.png`` and ``flow_density.png`` (created).
        reference_qmax_veh_h: the reference line on the flow figure; the paper's when omitted.

    Returns:
        The two image paths.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    reference = paper_qmax_veh_h() if reference_qmax_veh_h is None else reference_qmax_veh_h
    k_max = max(fit.k_j_veh_km, float(observations.density_veh_km.max())) * 1.05
    k_line = np.linspace(0.0, fit.k_j_veh_km, 400)
    point_style: dict[str, Any] = {"s": 4, "alpha": 0.25, "color": "tab:blue", "linewidths": 0}
    label = f"observations (n = {fit.n_points})"

    fig, ax = plt.subplots(figsize=(7, 4.5), dpi=120)
    ax.scatter(observations.density_veh_km, observations.speed_kmh, label=label, **point_style)
    ax.plot(
        k_line,
        fit.speed_kmh(k_line),
        color="tab:red",
        lw=2,
        label=(
            f"Greenshields fit: v = {fit.v_f_kmh:.1f}·(1 - k/{fit.k_j_veh_km:.1f})  "
            f"R² = {fit.r2:.3f}"
        ),
    )
    ax.set(
        xlabel="density k (veh/km)",
        ylabel="speed v (km/h)",
        title="Speed-density relation",
        xlim=(0, k_max),
        ylim=(0, max(fit.v_f_kmh, float(observations.speed_kmh.max())) * 1.08),
    )
    ax.grid(alpha=0.3)
    ax.legend(loc="upper right")
    fig.tight_layout()
    speed_path = out / SPEED_DENSITY_PNG
    fig.savefig(speed_path)
    plt.close(fig)

    fig, ax = plt.subplots(figsize=(7, 4.5), dpi=120)
    flow = observations.speed_kmh * observations.density_veh_km
    ax.scatter(observations.density_veh_km, flow, label=f"{label}, q = v·k", **point_style)
    ax.plot(k_line, fit.flow_veh_h(k_line), color="tab:red", lw=2, label="q = v_f·k·(1 - k/k_j)")
    ax.plot([fit.k_c_veh_km], [fit.q_max_veh_h], "o", color="black", ms=7, zorder=5)
    ax.vlines(fit.k_c_veh_km, 0, fit.q_max_veh_h, colors="black", linestyles=":", lw=1)
    ax.annotate(
        f"q_max = {fit.q_max_veh_h:.0f} veh/h\nat k_c = {fit.k_c_veh_km:.1f} veh/km",
        (fit.k_c_veh_km, fit.q_max_veh_h),
        xytext=(10, 12),
        textcoords="offset points",
    )
    ax.axhline(reference, color="tab:green", ls="--", lw=1.5, label=f"paper: {reference:.0f} veh/h")
    ax.set(
        xlabel="density k (veh/km)",
        ylabel="flow q (veh/h)",
        title="Flow-density relation",
        xlim=(0, k_max),
        ylim=(0, max(fit.q_max_veh_h, reference, float(flow.max())) * 1.15),
    )
    ax.grid(alpha=0.3)
    ax.legend(loc="upper right", fontsize="small")
    fig.tight_layout()
    flow_path = out / FLOW_DENSITY_PNG
    fig.savefig(flow_path)
    plt.close(fig)
    return speed_path, flow_path


# --- the cache ---------------------------------------------------------------------------------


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


@dataclass(frozen=True)
class QmaxChoice:
    """The maximum flow that feeds the Webster flow ratios, and where it came from."""

    qmax_veh_h: float
    source: str

    def to_dict(self) -> dict[str, float | str]:
        return {"qmax_veh_h": self.qmax_veh_h, "source": self.source}


def resolve_qmax(
    spec: str,
    *,
    seed: int = 0,
    cache_file: Path | None = None,
    progress: Any = None,
) -> QmaxChoice:
    """Turn a ``--qmax`` value into a maximum flow.

    Args:
        spec: ``paper`` (the paper's 1679 veh/h), ``calibrated`` (ours, see
            :func:`calibrated_qmax`) or a positive number in veh/h.
        seed, cache_file, progress: passed to :func:`calibrated_qmax` for ``calibrated``.

    Raises:
        ValueError: anything else.

    >>> resolve_qmax("paper")
    QmaxChoice(qmax_veh_h=1679.0, source='paper (Sec. III-B, VTD map)')
    >>> resolve_qmax("1800")
    QmaxChoice(qmax_veh_h=1800.0, source='given (--qmax 1800)')
    """
    text = str(spec).strip()
    word = text.lower()
    if word == "paper":
        return QmaxChoice(paper_qmax_veh_h(), "paper (Sec. III-B, VTD map)")
    if word == "calibrated":
        path = cache_file or cache_file_path()
        record, _ = load_or_calibrate(seed=seed, cache_file=path, progress=progress)
        return QmaxChoice(
            record.fit.q_max_veh_h,
            f"calibrated (SUMO ring sweep, seed {record.seed}, key {record.key}, {path})",
        )
    try:
        value = float(text)
    except ValueError:
        value = math.nan
    if not math.isfinite(value) or value <= 0:
        raise ValueError(
            f"--qmax expects paper, calibrated or a positive number in veh/h, got {spec!r}"
        )
    return QmaxChoice(value, f"given (--qmax {text})")


# --- the command -------------------------------------------------------------------------------


def _parse_amounts(text: str) -> tuple[int, ...]:
    try:
        amounts = tuple(int(part) for part in text.replace(" ", "").split(",") if part)
    except ValueError as exc:
        raise ValueError(
            f"--amounts expects comma-separated whole vehicle amounts like 20,100,300, got {text!r}"
        ) from exc
    if not amounts:
        raise ValueError(f"--amounts expects at least one vehicle amount, got {text!r}")
    return amounts


def _summary_table(fit: GreenshieldsFit, source: str) -> Any:
    from rich.table import Table

    table = Table(title="Greenshields calibration", caption=source)
    table.add_column("quantity")
    table.add_column("ours", justify="right")
    table.add_column("paper", justify="right")
    table.add_row("free-flow speed v_f", f"{fit.v_f_kmh:.2f} km/h", "")
    table.add_row("jam density k_j", f"{fit.k_j_veh_km:.2f} veh/km", "")
    table.add_row("critical density k_c", f"{fit.k_c_veh_km:.2f} veh/km", "")
    table.add_row(
        "maximum flow q_max", f"{fit.q_max_veh_h:.0f} veh/h", f"{paper_qmax_veh_h():.0f} veh/h"
    )
    table.add_row("R²", f"{fit.r2:.4f}", "")
    table.add_row("residual std", f"{fit.residual_std_kmh:.2f} km/h", "")
    table.add_row("points", f"{fit.n_points}", "")
    return table


def calibrate_command(
    csv_file: Annotated[
        Path | None,
        typer.Option(
            "--csv",
            help="Fit this CSV (columns speed_kmh and spacing_m or density_veh_km) instead of "
            "running the SUMO ring sweep.",
        ),
    ] = None,
    out: Annotated[
        Path, typer.Option("--out", help="Folder for speed_density.png and flow_density.png.")
    ] = Path("results/calibration"),
    json_output: Annotated[
        bool, typer.Option("--json", help="Print only a JSON object on stdout.")
    ] = False,
    seed: Annotated[int, typer.Option("--seed", help="Seed of SUMO and the perturbations.")] = 0,
    amounts: Annotated[
        str | None,
        typer.Option(
            "--amounts", help="Comma-separated vehicle amounts on the ring (default sweep)."
        ),
    ] = None,
    duration: Annotated[
        float | None, typer.Option("--duration", help="Sampling time per amount, simulated s.")
    ] = None,
) -> None:
    """Fit Greenshields' speed-density line to our ring (or a CSV) and derive the maximum flow.

    The SUMO result is stored in the calibration cache, where ``--qmax calibrated`` finds it.
    """
    from rich.console import Console

    err = Console(stderr=True)
    cache_path: Path | None = None
    record: CalibrationRecord | None = None
    if csv_file is not None:
        if amounts is not None or duration is not None:
            raise ValueError("--amounts and --duration set the SUMO sweep, got them with --csv")
        observations, fit = fit_csv(csv_file)
        source = f"CSV {csv_file}"
    else:
        from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn

        from signalsight.sim.calibration import SweepSettings

        options: dict[str, Any] = {}
        if amounts is not None:
            options["amounts"] = _parse_amounts(amounts)
        if duration is not None:
            options["duration_s"] = duration
        settings = SweepSettings(**options)
        cache_path = cache_file_path()
        with Progress(
            TextColumn("SUMO ring sweep"),
            BarColumn(),
            TextColumn("{task.percentage:>3.0f}%"),
            TimeElapsedColumn(),
            console=err,
            transient=True,
        ) as bar:
            task = bar.add_task("sweep", total=None)

            def progress(done: int, total: int) -> None:
                bar.update(task, completed=done, total=total)

            # always a fresh sweep: the figures need the samples, and the cache keeps only fits
            record, samples = load_or_calibrate(
                settings, seed=seed, cache_file=cache_path, progress=progress, refresh=True
            )
        observations = Observations(samples.speed_kmh, samples.density_veh_km, "sumo")
        fit = record.fit
        source = f"SUMO ring, {len(settings.amounts)} amounts, seed {seed}"

    speed_png, flow_png = write_figures(observations, fit, out)
    if json_output:
        payload: dict[str, Any] = {
            **fit.to_dict(),
            "paper_q_max_veh_h": paper_qmax_veh_h(),
            "source": source,
            "figures": [str(speed_png), str(flow_png)],
        }
        if record is not None:
            payload |= {
                "seed": record.seed,
                "wall_s": record.wall_s,
                "loop_length_m": record.loop_length_m,
                "cache_file": str(cache_path),
                "cache_key": record.key,
            }
        typer.echo(json.dumps(payload, indent=2))
        return
    out_console = Console()
    out_console.print(_summary_table(fit, source))
    out_console.print(f"figures: {speed_png}, {flow_png}")
    if record is not None:
        out_console.print(
            f"stored for --qmax calibrated: {cache_path} (key {record.key}), "
            f"sweep {record.wall_s:.1f} s"
        )
