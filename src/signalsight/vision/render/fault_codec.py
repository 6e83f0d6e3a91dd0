"""The ``h264`` camera fault's codec: one camera's H.264 stream, encoded and decoded per frame.

:class:`StreamEncoder` runs PyAV's libx264 as a live camera does (no B-frames nor look-ahead, a
2 s GOP, CBR-like), so the artefacts are temporal: smearing on motion, quality pulsing with the
key frames. Without PyAV (or without libx264 in its FFmpeg) it falls back to a JPEG of matching
quality per frame. :class:`~signalsight.vision.render.faults.Faults` keeps one per camera.
"""

from __future__ import annotations

from fractions import Fraction
from typing import TYPE_CHECKING, Any

import cv2
import numpy as np

if TYPE_CHECKING:
    from signalsight.vision.render.fault_config import FaultConfig

__all__ = ["StreamEncoder"]


class StreamEncoder:
    """One camera's H.264 encoder and decoder (PyAV libx264), or a JPEG stand-in without PyAV.

    Calling it with a BGR frame returns the frame as the stream delivers it (encoded, decoded).

    Args:
        width: the frame's width in pixels (an odd size is padded for the encoder).
        height: the frame's height.
        config: the faults: ``h264_kbps``, ``h264_fps`` and ``fps`` (the key-frame interval).
    """

    def __init__(self, width: int, height: int, config: FaultConfig) -> None:
        self.width, self.height = width, height
        self.kbps = config.h264_kbps
        self.stream_fps = config.h264_fps
        self._enc: Any = None
        self._dec: Any = None
        self._n = 0
        try:
            import av

            self._av = av
            enc = av.CodecContext.create("libx264", "w")
            enc.width, enc.height = width + width % 2, height + height % 2
            enc.pix_fmt = "yuv420p"
            rate = Fraction(config.h264_fps).limit_denominator(1000)
            enc.time_base = 1 / rate
            enc.framerate = rate
            enc.bit_rate = int(config.h264_kbps * 1000)
            kbps = int(config.h264_kbps)
            # a live camera: no B-frames nor look-ahead, a 2 s GOP in delivered frames, CBR-like
            gop = max(1, round(2.0 * config.fps))
            enc.options = {
                "preset": "ultrafast",  # a camera's cheap encoder: no CABAC, few modes
                "tune": "zerolatency",
                "x264-params": (
                    f"keyint={gop}:min-keyint={gop}:scenecut=0:bframes=0:"
                    f"vbv-maxrate={kbps}:vbv-bufsize={kbps}:threads=1"
                ),
            }
            enc.open()
            self._enc = enc
            self._dec = av.CodecContext.create("h264", "r")
            self._dec.thread_count = 1
        except Exception:  # no PyAV, or no libx264 in its FFmpeg
            self._enc = None

    @property
    def uses_h264(self) -> bool:
        return self._enc is not None

    def __call__(self, img: np.ndarray) -> np.ndarray:
        if self._enc is None:
            return self._jpeg(img)
        h, w = img.shape[:2]
        src = img
        if (w, h) != (self._enc.width, self._enc.height):
            src = cv2.copyMakeBorder(
                img, 0, self._enc.height - h, 0, self._enc.width - w, cv2.BORDER_REPLICATE
            )
        vf = self._av.VideoFrame.from_ndarray(src, format="bgr24")
        vf.pts = self._n
        self._n += 1
        out = None
        for packet in self._enc.encode(vf):
            for decoded in self._dec.decode(packet):
                out = decoded.to_ndarray(format="bgr24")
        if out is None:  # the encoder held the frame back (it should not, with zerolatency)
            return img
        return np.ascontiguousarray(out[:h, :w])

    def _jpeg(self, img: np.ndarray) -> np.ndarray:
        # the same bits per frame as the stream would give, as a JPEG quality (rough)
        kbit_per_frame = self.kbps / self.stream_fps
        quality = int(np.clip(kbit_per_frame * 0.5, 5, 60))
        ok, buf = cv2.imencode(".jpg", img, [cv2.IMWRITE_JPEG_QUALITY, quality])
        out = cv2.imdecode(buf, cv2.IMREAD_COLOR) if ok else None
        return img if out is None else np.asarray(out)

    def close(self) -> None:
        self._enc = None
        self._dec = None
