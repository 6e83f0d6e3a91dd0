"""Real camera frames for training the bundled detector, gathered from public repositories at
pinned commits and written in the benchmark's COCO format (:mod:`signalsight.vision.detect.dataset`,
every scene marked ``split = "train"``).

``python -m signalsight.experiments.train.real_frames --out DIR --repo OWNER/NAME=GITDIR ...
--darknet-weights yolov3-tiny.weights --darknet-cfg yolov3-tiny.cfg``

Each ``--repo`` names a clone (bare or not) of a source below, e.g. made with ``git clone
https://github.com/dssg/air_pollution_estimation``; files are read at the pinned commit with
``git show``. None of these scenes is a scene of the reported benchmark (``data/real-cameras``):
the benchmark's London cameras are 03604, 06514 and 07355, its Singapore camera 2702, its Dresden
clips OTVision's; the sources here are other cameras.

Labels:

- **human labels where the source has them**: the CVAT tracks of the London clips (DSSG /
  Imperial College), the Roboflow export's YOLO labels (ATL overpass set), OTLabels' YOLO labels;
  boxes the teacher finds that overlap no human box become ignore regions (a vehicle the labeller
  skipped must not be taught as background);
- **teacher pseudo-labels elsewhere** (the Singapore stills): YOLOv3-Tiny with its original COCO
  weights (car, bus, truck, motorbike) at three input sizes and on 2x2 tiles, merged by NMS;
  a box of confidence >= 0.4 is a target, 0.15-0.4 an ignore region; it misses most vehicles in
  these high wide views, so the whole frame is also an ignore region: the frames teach what
  vehicles look like, never what background is.
"""

from __future__ import annotations

import argparse
import json
import math
import subprocess
import sys
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import cv2
import numpy as np

__all__ = ["SOURCES", "Source", "main", "teacher_boxes"]

CATEGORIES = ("car", "van", "truck", "bus", "motorbike")
VEHICLE_CLASSES = {"car": "car", "bus": "bus", "truck": "truck", "motorbike": "motorbike"}


@dataclass(frozen=True)
class Source:
    """One source repository at a pinned commit, and what is taken from it."""

    name: str
    repo: str
    commit: str
    licence: str
    credit: str
    kind: str  # "cvat-clips", "yolo-export", "stills"
    paths: tuple[str, ...] = ()
    every: int = 10  # clips: every n-th frame


SOURCES = (
    Source(
        "london-train",
        "dssg/air_pollution_estimation",
        "0e4172e7cecd98b834d728a3a06e39f71c8cc7b2",
        "footage: Transport for London JamCam open data (TfL open-data terms, attribution "
        "'Powered by TfL Open Data'); CVAT labels: MIT (c) 2019 Imperial College London",
        "Transport for London; DSSG 2019 / Imperial College London",
        "cvat-clips",
        (
            "2019-06-28_13-02-35.503167_00001.03601",
            "2019-07-02_09-01-45.122302_00001.03601",
            "2019-06-28_13-03-14.659770_00001.08926",
        ),
    ),
    Source(
        "atl-overpass",
        "yuskun/object_detected",
        "aa099629e3c774c7c77fd9404f39f355be164941",
        "CC BY 4.0 (Roboflow Universe finalproject-bqip3/atl-version-2 v12, README.dataset.txt)",
        "finalproject-bqip3 on Roboflow Universe",
        "yolo-export",
        ("datasets/car",),
    ),
    Source(
        "singapore-train",
        "Hahalong4896/TuasTrafficMonitoring",
        "080827614f0a5f75d19a363c25679025af7eb416",
        "LTA Singapore traffic camera images (also served by data.gov.sg under the Singapore "
        "Open Data Licence); the collecting repository states no licence",
        "Land Transport Authority Singapore; collected by Hahalong4896",
        "stills",
        ("camera_2701_", "camera_4703_", "camera_4713_", "camera_4714_"),
        every=2,
    ),
)


def _git(gitdir: Path, *args: str) -> bytes:
    return subprocess.run(
        ["git", f"--git-dir={_git_dir(gitdir)}", *args], check=True, capture_output=True
    ).stdout


def _git_dir(path: Path) -> Path:
    return path / ".git" if (path / ".git").exists() else path


def _files(gitdir: Path, commit: str, prefix: str = "") -> list[str]:
    out = _git(gitdir, "ls-tree", "-r", "--name-only", commit, *([prefix] if prefix else []))
    return out.decode().splitlines()


def _read(gitdir: Path, commit: str, path: str) -> bytes:
    return _git(gitdir, "show", f"{commit}:{path}")


_TEACHERS: dict[tuple[int, int], Any] = {}


def teacher_boxes(
    image: np.ndarray, weights: Path, cfg: Path, names: Path
) -> tuple[np.ndarray, np.ndarray]:
    """YOLOv3-Tiny's vehicle boxes in ``image`` (xyxy) and their confidences: three input sizes
    and 2x2 tiles at twice the scale, merged by class-agnostic NMS at IoU 0.5."""
    import supervision as sv

    from signalsight.vision.detect import create_detector

    h, w = image.shape[:2]
    found: list[tuple[np.ndarray, np.ndarray]] = []

    def run(img: np.ndarray, size: int, dx: int, dy: int) -> None:
        ih = max(64, int(round(size * img.shape[0] / img.shape[1] / 32) * 32))
        key = (size, ih)
        if key not in _TEACHERS:
            _TEACHERS[key] = create_detector(
                "darknet",
                cfg=str(cfg),
                weights=str(weights),
                names=str(names),
                input_size_px=size,
                input_height_px=ih,
                conf_threshold=0.15,
            )
        d = _TEACHERS[key].detect(img)
        keep = np.array([str(c) in VEHICLE_CLASSES for c in d.data["class_name"]], bool)
        if keep.any():
            found.append((d.xyxy[keep] + [dx, dy, dx, dy], d.confidence[keep]))

    for size in (416, 832, 1280):
        run(image, size, 0, 0)
    th, tw = math.ceil(h * 0.6), math.ceil(w * 0.6)
    for ty in (0, h - th):
        for tx in (0, w - tw):
            run(image[ty : ty + th, tx : tx + tw], 832, tx, ty)
    if not found:
        return np.zeros((0, 4)), np.zeros(0)
    xyxy = np.concatenate([f[0] for f in found]).astype(np.float32)
    conf = np.concatenate([f[1] for f in found]).astype(np.float32)
    merged = sv.Detections(xyxy=xyxy, confidence=conf, class_id=np.zeros(len(conf), int))
    merged = merged.with_nms(threshold=0.5, class_agnostic=True)
    return merged.xyxy, np.asarray(merged.confidence)


def _overlaps(box: np.ndarray, others: np.ndarray) -> bool:
    if not len(others):
        return False
    ix = np.clip(np.minimum(box[2], others[:, 2]) - np.maximum(box[0], others[:, 0]), 0, None)
    iy = np.clip(np.minimum(box[3], others[:, 3]) - np.maximum(box[1], others[:, 1]), 0, None)
    area = max((box[2] - box[0]) * (box[3] - box[1]), 1e-9)
    return bool(np.any(ix * iy / area > 0.3))


class _Writer:
    """A COCO folder being written."""

    def __init__(self, out: Path, source: Source) -> None:
        self.out = out
        self.source = source
        (out / "images").mkdir(parents=True, exist_ok=True)
        self.images: list[dict[str, Any]] = []
        self.annotations: list[dict[str, Any]] = []
        self.scenes: dict[str, dict[str, Any]] = {}

    def add(self, scene: str, name: str, image: np.ndarray, labels: list[tuple]) -> None:
        """``labels``: (xyxy, class, occluded, crowd) per box."""
        image_id = len(self.images) + 1
        file = f"images/{scene}/{name}.jpg"
        (self.out / "images" / scene).mkdir(parents=True, exist_ok=True)
        cv2.imwrite(str(self.out / file), image, [cv2.IMWRITE_JPEG_QUALITY, 92])
        h, w = image.shape[:2]
        self.images.append(
            {"id": image_id, "file_name": file, "width": w, "height": h, "scene": scene}
        )
        for xyxy, cls, occluded, crowd in labels:
            x1, y1, x2, y2 = (
                float(np.clip(v, 0, lim)) for v, lim in zip(xyxy, (w, h, w, h), strict=True)
            )
            if x2 - x1 < 1 or y2 - y1 < 1:
                continue
            self.annotations.append(
                {
                    "id": len(self.annotations) + 1,
                    "image_id": image_id,
                    "category_id": CATEGORIES.index(cls) + 1 if cls in CATEGORIES else 1,
                    "bbox": [round(x1, 1), round(y1, 1), round(x2 - x1, 1), round(y2 - y1, 1)],
                    "area": round((x2 - x1) * (y2 - y1), 1),
                    "iscrowd": int(crowd),
                    "occluded": bool(occluded),
                }
            )
        self.scenes.setdefault(
            scene,
            {
                "name": scene,
                "split": "train",
                "source": f"github.com/{self.source.repo} @ {self.source.commit}",
                "licence": self.source.licence,
                "credit": self.source.credit,
            },
        )

    def close(self) -> None:
        data = {
            "info": {"description": f"signalsight training frames: {self.source.name}"},
            "images": self.images,
            "annotations": self.annotations,
            "categories": [{"id": k + 1, "name": c} for k, c in enumerate(CATEGORIES)],
            "scenes": list(self.scenes.values()),
        }
        (self.out / "annotations.json").write_text(json.dumps(data, indent=1) + "\n")


def _cvat_clips(src: Source, gitdir: Path, out: _Writer, teacher: Any) -> None:
    files = _files(gitdir, src.commit, "data/setup/annotations")
    for clip in src.paths:
        video = next(f for f in files if f.endswith(f"{clip}.mp4"))
        xmls = [f for f in files if f.endswith(f"{clip}.xml")]
        tracks = ET.fromstring(_read(gitdir, src.commit, xmls[0])) if xmls else None
        tmp = out.out / "_clip.mp4"
        tmp.write_bytes(_read(gitdir, src.commit, video))
        cap = cv2.VideoCapture(str(tmp))
        scene = "london-" + clip.split("_")[-1]
        k = 0
        while True:
            ok, frame = cap.read()
            if not ok:
                break
            if k % src.every == 0:
                human = []
                if tracks is not None:
                    for box in tracks.iter("box"):
                        if int(box.get("frame", "-1")) == k and box.get("outside") == "0":
                            kind = {a.get("name"): a.text for a in box.iter("attribute")}
                            cls = kind.get("type") or "car"
                            xyxy = [float(box.get(n, "nan")) for n in ("xtl", "ytl", "xbr", "ybr")]
                            human.append((xyxy, cls, box.get("occluded") == "1", False))
                boxes = np.array([h[0] for h in human], float).reshape(-1, 4)
                t_xyxy, _ = teacher(frame)
                extra = [(b, "car", False, True) for b in t_xyxy if not _overlaps(b, boxes)]
                if human or tracks is None:
                    out.add(scene, f"{clip[-11:]}_f{k:04d}", frame, human + extra)
            k += 1
        tmp.unlink()


def _yolo_export(src: Source, gitdir: Path, out: _Writer) -> None:
    root = src.paths[0]
    names = ["bike", "bus", "car", "truck"]
    cls_map = {"bike": "motorbike", "bus": "bus", "car": "car", "truck": "truck"}
    files = _files(gitdir, src.commit, root)
    for f in sorted(p for p in files if "/images/" in p and p.endswith(".jpg")):
        label = f.replace("/images/", "/labels/").rsplit(".", 1)[0] + ".txt"
        if label not in files:
            continue
        rows = [r.split() for r in _read(gitdir, src.commit, label).decode().splitlines() if r]
        if not rows:
            continue  # an image with no boxes though vehicles are in it: not a negative
        buf = np.frombuffer(_read(gitdir, src.commit, f), np.uint8)
        image = cv2.imdecode(buf, cv2.IMREAD_COLOR)
        if image is None:
            raise ValueError(f"{src.name}: {f} is not an image OpenCV can read")
        h, w = image.shape[:2]
        labels = []
        for r in rows:
            c, cx, cy, bw, bh = int(r[0]), *(float(v) for v in r[1:5])
            xyxy = [(cx - bw / 2) * w, (cy - bh / 2) * h, (cx + bw / 2) * w, (cy + bh / 2) * h]
            labels.append((xyxy, cls_map[names[c]], False, False))
        frame_id = Path(f).name.split("_png.rf.")[0].split("_jpg.rf.")[0]
        out.add("atl-overpass", f"{frame_id}_{Path(f).stem[-8:]}", image, labels)


def _stills(src: Source, gitdir: Path, out: _Writer, teacher: Any) -> None:
    files = sorted(_files(gitdir, src.commit, "traffic_images"))
    for prefix in src.paths:
        chosen = [f for f in files if Path(f).name.startswith(prefix)][:: src.every]
        scene = "singapore-" + prefix.split("_")[1]
        for f in chosen:
            image = cv2.imdecode(np.frombuffer(_read(gitdir, src.commit, f), np.uint8), 1)
            if image is None:
                raise ValueError(f"{src.name}: {f} is not an image OpenCV can read")
            xyxy, conf = teacher(image)
            labels = [(b, "car", False, bool(c < 0.4)) for b, c in zip(xyxy, conf, strict=True)]
            # the teacher misses most vehicles here: no part of the frame is taught as
            # background, only its confident boxes as vehicles (one ignore region over it all)
            h, w = image.shape[:2]
            labels.append(([0, 0, w, h], "car", False, True))
            out.add(scene, Path(f).stem, image, labels)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m signalsight.experiments.train.real_frames",
        description=__doc__.split("\n")[0],
    )
    parser.add_argument("--out", type=Path, required=True)
    parser.add_argument("--repo", action="append", default=[], help="OWNER/NAME=GITDIR")
    parser.add_argument("--darknet-weights", type=Path, required=True)
    parser.add_argument("--darknet-cfg", type=Path, required=True)
    parser.add_argument("--names", type=Path, required=True, help="coco.names")
    parser.add_argument("--only", default=None, help="comma-separated source names")
    args = parser.parse_args(list(sys.argv[1:] if argv is None else argv))
    repos = dict(r.split("=", 1) for r in args.repo)
    only = set(args.only.split(",")) if args.only else None

    def teacher(image: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return teacher_boxes(image, args.darknet_weights, args.darknet_cfg, args.names)

    for src in SOURCES:
        if only is not None and src.name not in only:
            continue
        if src.repo not in repos:
            print(f"skipping {src.name}: no --repo {src.repo}=GITDIR given", file=sys.stderr)
            continue
        gitdir = Path(repos[src.repo])
        writer = _Writer(args.out / src.name, src)
        if src.kind == "cvat-clips":
            _cvat_clips(src, gitdir, writer, teacher)
        elif src.kind == "yolo-export":
            _yolo_export(src, gitdir, writer)
        else:
            _stills(src, gitdir, writer, teacher)
        writer.close()
        n_box = sum(1 for a in writer.annotations if not a["iscrowd"])
        print(f"{src.name}: {len(writer.images)} images, {n_box} boxes -> {writer.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
