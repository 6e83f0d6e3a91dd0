"""``docs/results.md`` and the README's headline table, generated from ``reproduce``'s JSON.

No table of results is written by hand: ``signalsight reproduce --out DIR`` writes
``DIR/results.json`` and ``DIR/results.md`` (this page); the repository keeps the JSON of the
latest full run as ``docs/results.json``, and CI regenerates the page and the README's table from
it and fails where they differ (``--check``). It also runs ``reproduce --sensor truth`` and holds
the truth rows it gets against the stored ones (``--truth``), so the stored run cannot fall
behind the code::

    python -m signalsight.experiments.paper.results_page docs/results.json --page docs/results.md \\
        --readme README.md [--check] [--truth DIR/results.json]
"""

from __future__ import annotations

import argparse
import json
import math
import statistics
import sys
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from signalsight.experiments.paper.report import markdown_tables

__all__ = [
    "README_BEGIN",
    "README_END",
    "STAGES",
    "compare_truth_rows",
    "distinct_runs",
    "headline_markdown",
    "replace_readme_block",
    "results_markdown",
]

README_BEGIN = "<!-- results:begin (generated from docs/results.json; do not edit) -->"
README_END = "<!-- results:end -->"
TRUTH_FIELDS = ("avg_speed_kmh", "time_lost_per_pass_s", "sumo_time_loss_per_pass_s", "passes")
STAGES = ("render_s", "detect_s", "track_s", "count_s", "sumo_s", "control_s")


def distinct_runs(rows: Sequence[Mapping[str, Any]]) -> list[Mapping[str, Any]]:
    """One row per distinct run (group 0.150 and 50/50 are the same run, listed twice)."""
    seen: dict[tuple[Any, ...], Mapping[str, Any]] = {}
    for r in rows:
        key = (r["left"], r["right"], r["controller"], r.get("sensor"), r.get("seed"))
        seen.setdefault(key, r)
    return list(seen.values())


def _name(row: Mapping[str, Any]) -> str:
    c = row["controller"]
    return c if row.get("sensor") is None else f"{c} ({row['sensor']})"


def _made_by(data: Mapping[str, Any]) -> str:
    p = data.get("provenance", {})
    v = p.get("versions", {})
    return (
        f"`{p.get('command', 'signalsight reproduce')}` — signalsight {v.get('signalsight')}, "
        f"SUMO {v.get('eclipse-sumo')} (libsumo {v.get('libsumo')}), Python {p.get('python')}; "
        f"seed {data.get('seed')}, {data.get('duration_s', 0):.0f} s per run"
    )


def headline_markdown(data: Mapping[str, Any]) -> str:
    """The README's table: SUMO time loss per junction pass in experiment 2, every controller
    and sensor of the run, with the vision runs' counting accuracy."""
    rows = [r for r in data["rows"] if r.get("experiment") == 2]
    columns: list[str] = []
    counted: list[str] = []
    cells: dict[str, dict[str, str]] = {}
    for r in rows:
        name = _name(r)
        if name not in columns:
            columns.append(name)
        values = cells.setdefault(r["group"], {})
        values[name] = f"{r['sumo_time_loss_per_pass_s']:.2f}"
        if r.get("counting_accuracy") is not None:
            column = f"counted, {r['controller']} (vision)"
            if column not in counted:
                counted.append(column)
            values[column] = f"{100 * r['counting_accuracy']:.1f} %"
    header = ["flow ratio", *columns, *counted]
    lines = [
        "| " + " | ".join(header) + " |",
        "|" + "|".join("---" if i == 0 else "---:" for i in range(len(header))) + "|",
    ]
    for group, values in cells.items():
        lines.append("| " + " | ".join([group, *(values.get(c, "—") for c in header[1:])]) + " |")
    lines.append("")
    lines.append(f"Made by {_made_by(data)}. The whole run: [results page](docs/results.md).")
    return "\n".join(lines)


def _cost_markdown(data: Mapping[str, Any]) -> list[str]:
    """Where the vision runs' time went: per stage, the median over runs and the sum."""
    runs = [r for r in distinct_runs(data["rows"]) if r.get("vision")]
    if not runs:
        return []
    timings = [r["vision"]["timings_s"] for r in runs]
    stages = [s for s in STAGES if any(s in t for t in timings)]
    frames = [float(t.get("frames", 0)) for t in timings]
    out = [
        "## What the vision runs cost",
        "",
        f"{len(runs)} vision runs, {int(sum(frames))} camera frames in all. Seconds of one "
        "core per run, by stage (`vision.timings_s` of each row):",
        "",
        "| stage | median per run (s) | all runs (s) | ms per camera frame |",
        "|---|---:|---:|---:|",
    ]
    total_frames = sum(frames) or math.nan
    for s in stages:
        values = [float(t.get(s, 0.0)) for t in timings]
        out.append(
            f"| {s.removesuffix('_s')} | {statistics.median(values):.1f} | {sum(values):.0f} | "
            f"{1000 * sum(values) / total_frames:.2f} |"
        )
    walls = [float(r["wall_s"]) for r in runs]
    out += [
        "",
        f"Wall time of a vision run: median {statistics.median(walls):.0f} s. The whole "
        f"reproduction took {data.get('wall_s', math.nan):.0f} s of wall time (runs kept from "
        "an interrupted earlier call count as nothing).",
        "",
    ]
    return out


def _counting_markdown(data: Mapping[str, Any]) -> list[str]:
    runs = [r for r in distinct_runs(data["rows"]) if r.get("vision")]
    if not runs:
        return []
    out = [
        "## Counting through the cameras",
        "",
        "Vehicles the cameras counted against those that crossed the stop lines (SUMO's count, "
        "which no controller reads in a vision run):",
        "",
        "| group | controller | counted | crossed | accuracy |",
        "|---|---|---:|---:|---:|",
    ]
    for r in runs:
        v = r["vision"]
        counted, true = sum(v["counted"].values()), sum(v["true"].values())
        out.append(
            f"| {r['group']} | {r['controller']} | {counted} | {true} | "
            f"{100 * r['counting_accuracy']:.1f} % |"
        )
    return [*out, ""]


def results_markdown(data: Mapping[str, Any]) -> str:
    """The whole page: how it was made, the headline, Tables V–VIII with SUMO's time loss, the
    counts through the cameras, the guard's record and the vision runs' cost."""
    violations = sum(int(r.get("guard_violations") or 0) for r in distinct_runs(data["rows"]))
    overrides = sum(int(r.get("service_overrides") or 0) for r in distinct_runs(data["rows"]))
    parts = [
        "# Results",
        "",
        "<!-- generated by `python -m signalsight.experiments.paper.results_page docs/results.json "
        "--page docs/results.md`; do not edit: CI regenerates it and fails where it differs -->",
        "",
        f"The paper's experiments 1 and 2 as made by {_made_by(data)}. The data are in "
        "[results.json](results.json); our reading of them against the paper is in "
        "[replica.md](replica.md).",
        "",
        "## Headline: SUMO time loss per junction pass, experiment 2 (s)",
        "",
        headline_markdown(data).replace("(docs/results.md)", "(results.md)"),
        "",
        "## Tables V–VIII, paper beside ours",
        "",
        "'paper' columns are the paper's tables; 'ours' are this run (eq. 12 from our average "
        "speed). 'SUMO' tables give SUMO's own time loss per junction pass.",
        "",
        markdown_tables(data["rows"]),
        "## The guard",
        "",
        f"Signal changes the guard refused over all runs: {violations}; stages it served "
        f"ahead of the controller's choice to keep the max-cycle bound: {overrides}.",
        "",
        *_counting_markdown(data),
        *_cost_markdown(data),
    ]
    return "\n".join(parts).rstrip() + "\n"


def replace_readme_block(readme: str, block: str) -> str:
    """``readme`` with the text between the results markers replaced by ``block``.

    Raises:
        ValueError: the markers are missing.
    """
    start, end = readme.find(README_BEGIN), readme.find(README_END)
    if start < 0 or end < start:
        raise ValueError(f"README: expected the markers {README_BEGIN!r} ... {README_END!r}")
    return readme[: start + len(README_BEGIN)] + "\n" + block + "\n" + readme[end:]


def compare_truth_rows(
    stored: Mapping[str, Any], fresh: Mapping[str, Any], *, digits: int = 3
) -> list[str]:
    """Differences between the truth-sensor rows (and fixed time) of two reproductions, where
    both ran the same SUMO; empty when they agree. Vision rows are not compared (a CI machine
    cannot afford them)."""

    def key(r: Mapping[str, Any]) -> tuple[Any, ...]:
        return (r["experiment"], r["group"], r["controller"], r.get("sensor"))

    def truth(data: Mapping[str, Any]) -> dict[tuple[Any, ...], Mapping[str, Any]]:
        return {key(r): r for r in data["rows"] if r.get("sensor") in (None, "truth")}

    problems = []
    a, b = truth(stored), truth(fresh)
    for k in sorted(set(a) | set(b), key=str):
        if k not in a or k not in b:
            problems.append(f"{k}: in only one of the two runs")
            continue
        for f in TRUTH_FIELDS:
            x, y = a[k].get(f), b[k].get(f)
            if isinstance(x, float) or isinstance(y, float):
                same = x is not None and y is not None and round(x, digits) == round(y, digits)
            else:
                same = x == y
            if not same:
                problems.append(f"{k} {f}: stored {x}, now {y}")
    return problems


def _sumo(data: Mapping[str, Any]) -> tuple[Any, Any]:
    v = data.get("provenance", {}).get("versions", {})
    return v.get("eclipse-sumo"), v.get("libsumo")


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0] if __doc__ else None)
    parser.add_argument("results", type=Path, help="reproduce's results.json")
    parser.add_argument("--page", type=Path, help="write (or --check) this results page")
    parser.add_argument("--readme", type=Path, help="the README whose headline block to fill")
    parser.add_argument("--check", action="store_true", help="fail where a file differs")
    parser.add_argument(
        "--truth",
        type=Path,
        help="a fresh `reproduce --sensor truth` results.json to hold "
        "against the stored run's truth rows",
    )
    args = parser.parse_args(argv)
    try:
        data = json.loads(args.results.read_text(encoding="utf-8"))
        data["rows"]
    except (OSError, ValueError, KeyError) as exc:
        print(f"results_page: {args.results}: expected reproduce's results.json ({exc})")
        return 2
    failed = False
    targets = []
    if args.page is not None:
        targets.append((args.page, results_markdown(data)))
    if args.readme is not None:
        readme = args.readme.read_text(encoding="utf-8")
        targets.append((args.readme, replace_readme_block(readme, headline_markdown(data))))
    for path, text in targets:
        current = path.read_text(encoding="utf-8") if path.is_file() else None
        if current == text:
            print(f"{path}: up to date with {args.results}")
        elif args.check:
            print(
                f"{path}: differs from what {args.results} gives; regenerate it with: python "
                f"-m signalsight.experiments.paper.results_page {args.results} --page ... "
                "--readme ..."
            )
            failed = True
        else:
            path.write_text(text, encoding="utf-8")
            print(f"wrote {path}")
    if args.truth is not None:
        fresh = json.loads(args.truth.read_text(encoding="utf-8"))
        if _sumo(fresh) != _sumo(data):
            print(f"truth rows not compared: SUMO {_sumo(fresh)} here, {_sumo(data)} stored")
        elif fresh.get("duration_s") != data.get("duration_s") or fresh.get("seed") != data.get(
            "seed"
        ):
            print("truth rows not compared: another duration or seed")
        else:
            problems = compare_truth_rows(data, fresh)
            for p in problems[:20]:
                print(f"stale: {p}")
            if problems:
                print(
                    f"{len(problems)} truth figures differ from {args.results}: rerun "
                    "`signalsight reproduce --out results` and copy results/results.json there"
                )
                failed = True
            else:
                print(f"truth rows agree with {args.results}")
    return 1 if failed else 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
