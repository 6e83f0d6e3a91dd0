"""The README's annotated real frames: a detector's boxes over frames of the real-camera benchmark,
beside the hand labels.

Green: the detector's boxes (score printed); white: the hand-labelled targets (vehicles at least
``--min-height-px`` tall, not occluded); grey: the ignore boxes (small, occluded, crowd regions).
Each frame is scaled to ``--height`` rows and the frames are put side by side.

    python benchmarks/real_frame_figure.py --out docs/img/real_detections.jpg
    python benchmarks/real_frame_figure.py --backend darknet --detector-option cfg=... --out x.png
"""

from __future__ import annotations

import argparse
from pathlib import Path

import cv2
import numpy as np

from signalsight.cli.parsing import parse_settings
from signalsight.vision.detect import create_detector, load_dataset

ROOT = Path(__file__).resolve().parents[1] / "data" / "real-cameras"
FRAMES = (
    "images/london-elephant-castle/f0120.jpg",
    "images/london-hyde-park-corner/f0060.jpg",
    "images/dresden-junction/a_f0030.jpg",
)


def draw(image: np.ndarray, boxes: np.ndarray, colour: tuple[int, int, int], width: int) -> None:
    for x1, y1, x2, y2 in boxes.round().astype(int):
        cv2.rectangle(image, (x1, y1), (x2 - 1, y2 - 1), colour, width, cv2.LINE_AA)


def text(image, what, at, scale, colour, thickness=1) -> None:
    cv2.putText(image, what, at, cv2.FONT_HERSHEY_SIMPLEX, scale, colour, thickness, cv2.LINE_AA)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--backend", default="bundled")
    parser.add_argument("--detector-option", action="append", default=[], metavar="KEY=VALUE")
    parser.add_argument("--min-height-px", type=float, default=32.0)
    parser.add_argument("--height", type=int, default=360, help="rows of each frame in the figure")
    parser.add_argument("--out", type=Path, required=True)
    args = parser.parse_args(argv)
    detector = create_detector(args.backend, **parse_settings(args.detector_option))
    by_path = {im.path.resolve(): im for im in load_dataset(ROOT).images}
    tiles = []
    for rel in FRAMES:
        im = by_path[(ROOT / rel).resolve()]
        frame = cv2.imread(str(im.path))
        det = detector.detect(frame)
        s = args.height / frame.shape[0]
        tile = cv2.resize(frame, (round(frame.shape[1] * s), args.height), cv2.INTER_LINEAR)
        targets, _, ignores = im.split(args.min_height_px)
        draw(tile, ignores * s, (150, 150, 150), 1)
        draw(tile, targets * s, (255, 255, 255), 1)
        draw(tile, det.xyxy * s, (40, 220, 40), 2)
        for (x1, y1, _, _), score in zip(det.xyxy * s, det.confidence, strict=True):
            text(tile, f"{score:.2f}", (int(x1), max(int(y1) - 3, 10)), 0.4, (40, 220, 40))
        label = f"{im.scene}: {len(det)} boxes, {len(targets)} targets"
        text(tile, label, (6, args.height - 8), 0.45, (0, 0, 0), 3)  # a dark outline under it
        text(tile, label, (6, args.height - 8), 0.45, (255, 255, 255))
        tiles.append(tile)
    gap = np.full((args.height, 4, 3), 255, np.uint8)
    figure = np.hstack([t for tile in tiles for t in (tile, gap)][:-1])
    args.out.parent.mkdir(parents=True, exist_ok=True)
    if not cv2.imwrite(str(args.out), figure):
        raise SystemExit(f"cannot write {args.out}")
    print(f"wrote {args.out} ({figure.shape[1]}x{figure.shape[0]})")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
