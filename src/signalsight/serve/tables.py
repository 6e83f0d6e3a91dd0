"""Reading the service's TOML tables: numbers, tables, paths and unknown keys, each error one
line naming the table and key."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

from signalsight.control.timing import TimingRules

__all__ = ["ConfigError"]


class ConfigError(ValueError):
    """A configuration that cannot run (one line: where, what was expected, what came)."""


def _where(path: str | Path, key: str) -> str:
    return f"{path}: {key}"


def _number(where: str, value: Any, *, low: float = 0.0, strict: bool = True) -> float:
    ok = not isinstance(value, bool) and isinstance(value, (int, float)) and math.isfinite(value)
    if not ok or (value <= low if strict else value < low):
        sign = ">" if strict else ">="
        raise ConfigError(f"{where}: expected a number {sign} {low:g}, got {value!r}")
    return float(value)


def _table(where: str, value: Any) -> dict[str, Any]:
    if not isinstance(value, dict):
        raise ConfigError(f"{where}: expected a table, got {value!r}")
    return value


def _unknown(where: str, table: dict[str, Any], allowed: set[str]) -> None:
    extra = sorted(set(table) - allowed)
    if extra:
        raise ConfigError(f"{where}: unknown key(s) {extra}; expected some of {sorted(allowed)}")


def _rel(base: Path, value: Any, where: str) -> Path:
    if not isinstance(value, str) or not value:
        raise ConfigError(f"{where}: expected a file path, got {value!r}")
    p = Path(value)
    return p if p.is_absolute() else base / p


def _rules(where: str, timing: dict[str, Any], n_stages: int) -> TimingRules:
    allowed = {"amber_s", "all_red_s", "min_green_s", "max_green_s", "max_cycle_s"}
    kwargs = {
        k: _number(f"{where}.{k}", v, strict=k != "all_red_s")
        for k, v in timing.items()
        if k in allowed
    }
    try:
        return TimingRules(n_phases=n_stages, **kwargs)
    except ValueError as exc:
        raise ConfigError(f"{where}: {exc}") from None
