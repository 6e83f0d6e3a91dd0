"""``signalsight count`` on the real clips of the benchmark, against our hand counts.

Each folder ``data/real-cameras/counts/<clip>/`` holds the lanes we drew (``lanes.json``: the two
sectors of each lane, in the clip's pixels) and the vehicles we counted by hand crossing from
sector 1 into sector 2 (``hand_counts.json``, with the frame and class of each). This runs the
same pipeline ``signalsight count VIDEO --lanes lanes.json`` runs (detector, ByteTrack, the
counter) at 5 frames/s and prints counted against hand-counted per lane.

    python benchmarks/count_real_clips.py [--backend bundled] [--counter robust] [--json]
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
from pathlib import Path

from signalsight.cli.parsing import parse_pairs
from signalsight.experiments.evaluate.counting import count_from_options
from signalsight.provenance import provenance

ROOT = Path(__file__).resolve().parents[1] / "data" / "real-cameras"


def run(backend: str, counter: str, options: tuple[tuple[str, object], ...]) -> list[dict]:
    rows = []
    for folder in sorted((ROOT / "counts").iterdir()):
        hand = json.loads((folder / "hand_counts.json").read_text())
        with tempfile.TemporaryDirectory() as tmp:
            summary = count_from_options(
                str(ROOT / hand["clip"]),
                lanes=folder / "lanes.json",
                backend=backend,
                fps=5.0,
                counter=counter,
                out=Path(tmp),
                no_video=True,
                detector_options=options,
            )
        for lane, h in hand["lanes"].items():
            rows.append(
                {
                    "clip": folder.name,
                    "lane": lane,
                    "hand": h["count"],
                    "counted": summary.totals.get(lane, 0),
                }
            )
    return rows


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--backend", default="bundled")
    parser.add_argument("--counter", default="robust")
    parser.add_argument("--detector-option", action="append", default=[], metavar="KEY=VALUE")
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args(argv)
    try:
        options = parse_pairs(args.detector_option, "--detector-option")
        rows = run(args.backend, args.counter, options)
    except ValueError as exc:
        print(f"count_real_clips: error: {exc}", file=sys.stderr)
        return 2
    hand = sum(r["hand"] for r in rows)
    err = sum(abs(r["counted"] - r["hand"]) for r in rows)
    exact = sum(r["counted"] == r["hand"] for r in rows)
    total = {"hand": hand, "abs_error": err, "lanes_exact": exact, "lanes": len(rows)}
    if args.json:
        out = {"rows": rows, "total": total, "provenance": provenance(sys.argv[1:])}
        print(json.dumps(out, indent=2))
        return 0
    for r in rows:
        mark = "" if r["counted"] == r["hand"] else "  <-"
        print(f"{r['clip']:32} {r['lane']:34} hand {r['hand']:2}  counted {r['counted']:2}{mark}")
    print(
        f"{exact} of {len(rows)} lanes exact; {hand} vehicles by hand, total absolute error {err} "
        f"({args.backend}, {args.counter})"
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
