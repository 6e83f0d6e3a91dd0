"""Frames from a video file or a stream URL, with timestamps, reconnects and a watchdog.

:class:`FrameSource` iterates :class:`Frame` objects (``index``, ``t_s``, ``image``):

* a **file** ends cleanly at its last frame; its times are ``index / fps`` (the file's frame rate,
  or ``fps`` when the file has none); an unreadable or zero-length file raises ``ValueError`` and
  a missing one ``OSError`` before the first frame;
* a **stream** (``rtsp://``, ``http://``, ... or a camera index) is timed by the monotonic clock
  (``clock``, read as each frame's read returns) from the first frame; when it drops (a failed
  read or open) it is reopened with exponential back-off (``backoff_s``, doubling up to
  ``backoff_max_s``) and after ``max_retries`` failed attempts in a row raises ``OSError``;
* a **watchdog**: frames are read by a reader thread; a read that hangs longer than
  ``read_timeout_s`` (5 s, on ``clock``) is abandoned and the source reopened, so the consumer never
  stalls.
  (A hung OpenCV read cannot be interrupted; the abandoned thread is a daemon and its capture is
  released when its read returns.)

``every`` keeps every k-th frame of a file (e.g. a 25 fps video processed at 5 fps).
"""

from __future__ import annotations

import logging
import math
import queue
import re
import threading
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any
from urllib.parse import urlsplit, urlunsplit

import cv2
import numpy as np

__all__ = ["Frame", "FrameSource", "is_stream"]

log = logging.getLogger(__name__)

POLL_S = 0.05  # the longest real wait between two looks at the clock while a read runs

STREAM_PREFIXES = ("rtsp://", "rtsps://", "rtmp://", "http://", "https://", "udp://", "tcp://")


_SECRET_KEYS = re.compile(r"(?i)^(pass(word)?|pwd|token|key|secret|auth|sig(nature)?)$")


def shown_source(source: str | int | Path) -> str:
    """``source`` as it may be shown or stored: a stream URL's user and password, and the values
    of query parameters that look like secrets, replaced by ``***``.

    >>> shown_source("rtsp://admin:hunter2@10.0.0.7:554/stream1?token=abc&ch=1")
    'rtsp://***@10.0.0.7:554/stream1?token=***&ch=1'
    >>> shown_source("clip.mp4"), shown_source(0)
    ('clip.mp4', '0')
    """
    text = str(source)
    if not is_stream(source) or text.isdigit():
        return text
    try:
        parts = urlsplit(text)
    except ValueError:
        return "<a stream URL that does not parse>"
    netloc = parts.netloc
    if "@" in netloc:
        netloc = "***@" + netloc.rsplit("@", 1)[1]
    query = "&".join(
        f"{k}=***" if _SECRET_KEYS.match(k) else (f"{k}={v}" if sep else k)
        for k, sep, v in (item.partition("=") for item in parts.query.split("&") if item)
    )
    return urlunsplit((parts.scheme, netloc, parts.path, query, parts.fragment))


def is_stream(source: str | int | Path) -> bool:
    """Whether ``source`` is a live stream (URL or camera index) rather than a file.

    >>> is_stream("rtsp://cam/1"), is_stream("clip.mp4"), is_stream(0)
    (True, False, True)
    """
    if isinstance(source, int):
        return True
    text = str(source)
    return text.lower().startswith(STREAM_PREFIXES) or text.isdigit()


@dataclass(frozen=True)
class Frame:
    """One frame: its index in the source (0-based), its time and the BGR image."""

    index: int
    t_s: float
    image: np.ndarray


CaptureFactory = Callable[[Any], Any]


class _ReadWatch:
    """What the watchdog sees of one reader thread: when its read in progress started."""

    def __init__(self) -> None:
        self.since: float | None = None  # a ``clock`` reading; None between reads


class FrameSource:
    """Iterate the frames of a file or stream (see the module docstring).

    Args:
        source: file path, URL or camera index.
        fps: the frame rate to assume where the file has none (> 0).
        every: keep every ``every``-th frame (files), >= 1.
        read_timeout_s: a read taking longer than this is abandoned and the source reopened.
        max_retries: failed reopen attempts in a row before giving up (streams; files reopen
            only after a hung read).
        backoff_s: first wait before reopening; doubles each attempt up to ``backoff_max_s``.
        capture_factory: builds the capture from the source (``cv2.VideoCapture``; tests pass
            fakes with ``isOpened``, ``read``, ``get``, ``set``, ``release``).
        clock: the monotonic clock (seconds) that times stream frames and hung reads
            (``time.monotonic``); tests pass a fake one that they move on.
        sleep: waits out the back-off (``time.sleep``).

    Raises:
        OSError: a missing file; a stream unreachable after ``max_retries``.
        ValueError: an empty or undecodable file, bad parameters.
    """

    def __init__(
        self,
        source: str | int | Path,
        *,
        fps: float | None = None,
        every: int = 1,
        read_timeout_s: float = 5.0,
        max_retries: int = 5,
        backoff_s: float = 0.5,
        backoff_max_s: float = 8.0,
        capture_factory: CaptureFactory | None = None,
        clock: Callable[[], float] = time.monotonic,
        sleep: Callable[[float], None] = time.sleep,
    ) -> None:
        if fps is not None and not (math.isfinite(fps) and fps > 0):
            raise ValueError(f"fps must be > 0 frames/s, got {fps}")
        if isinstance(every, bool) or not isinstance(every, int) or every < 1:
            raise ValueError(f"every must be an integer >= 1, got {every!r}")
        if not (math.isfinite(read_timeout_s) and read_timeout_s > 0):
            raise ValueError(f"read_timeout_s must be > 0 s, got {read_timeout_s}")
        if isinstance(max_retries, bool) or max_retries < 0:
            raise ValueError(f"max_retries must be >= 0, got {max_retries}")
        if not (backoff_s >= 0 and backoff_max_s >= backoff_s):
            raise ValueError(
                f"expected 0 <= backoff_s <= backoff_max_s, got {backoff_s} and {backoff_max_s}"
            )
        self.source = source
        self.stream = is_stream(source)
        self.shown = shown_source(source)  # in every message and log line: no credentials
        self.every = every
        self.read_timeout_s = read_timeout_s
        self.max_retries = max_retries
        self.backoff_s = backoff_s
        self.backoff_max_s = backoff_max_s
        self._factory = capture_factory or cv2.VideoCapture
        self._clock = clock
        self._sleep = sleep
        self.reconnects = 0
        if not self.stream:
            path = Path(str(source))
            if not path.exists():
                raise OSError(f"video file not found: {path}")
            if path.is_dir():
                raise ValueError(f"expected a video file, got a directory: {path}")
            if path.stat().st_size == 0:
                raise ValueError(f"video file is empty (0 bytes): {path}")
        cap: Any = self._open_checked()
        self._cap: Any = cap
        file_fps = float(cap.get(cv2.CAP_PROP_FPS) or 0.0)
        if not self.stream and math.isfinite(file_fps) and file_fps > 0:
            self.source_fps = file_fps
        elif fps is not None:
            self.source_fps = fps
        elif self.stream:
            self.source_fps = math.nan  # timed by the clock
        else:
            raise ValueError(f"{self.shown}: the file has no frame rate; pass fps")
        self.frame_count = int(cap.get(cv2.CAP_PROP_FRAME_COUNT) or 0) if not self.stream else 0

    @property
    def fps(self) -> float:
        """Frames per second delivered (the source's rate divided by ``every``)."""
        return self.source_fps / self.every

    # --- opening --------------------------------------------------------------------------

    def _open(self) -> Any:
        text = str(self.source)
        src: int | str = int(text) if self.stream and text.isdigit() else text
        cap = self._factory(src)
        if not cap.isOpened():
            cap.release()
            return None
        return cap

    def _open_checked(self) -> Any:
        cap = self._open()
        if cap is None and not self.stream:
            raise ValueError(f"cannot decode video file {self.shown}: not a readable video")
        if cap is None:
            cap = self._reopen_with_backoff(first=True)
        return cap

    def _reopen_with_backoff(self, *, first: bool = False) -> Any:
        wait = self.backoff_s
        for attempt in range(1, self.max_retries + 1):
            self._sleep(wait)
            cap = self._open()
            if cap is not None:
                if not first:
                    self.reconnects += 1
                log.warning("reconnected to %s after %d attempt(s)", self.shown, attempt)
                return cap
            log.warning("cannot open %s (attempt %d/%d)", self.shown, attempt, self.max_retries)
            wait = min(self.backoff_max_s, max(wait * 2.0, 1e-3))
        raise OSError(
            f"stream {self.shown} unreachable after {self.max_retries} retries "
            f"(back-off {self.backoff_s:g}-{self.backoff_max_s:g} s)"
        )

    # --- reading --------------------------------------------------------------------------

    def close(self) -> None:
        """Release a capture opened but not iterated (iteration releases its own)."""
        if self._cap is not None:
            self._cap.release()
            self._cap = None

    def _start_reader(self, cap: Any) -> tuple[queue.Queue, threading.Event, _ReadWatch]:
        frames: queue.Queue = queue.Queue(maxsize=4)
        stop = threading.Event()
        watch = _ReadWatch()

        def put(item: tuple[bool, Any, float]) -> None:
            while not stop.is_set():
                try:
                    frames.put(item, timeout=0.1)
                    return
                except queue.Full:
                    continue

        def read_loop() -> None:
            try:
                while not stop.is_set():
                    watch.since = self._clock()
                    ok, image = cap.read()
                    read_at = self._clock()  # the frame's time: when its read returned
                    watch.since = None
                    if stop.is_set():
                        break
                    put((ok, image, read_at))
                    if not ok:
                        break
            except Exception as exc:  # a crashing backend is a dropped stream
                put((False, exc, self._clock()))
            finally:
                cap.release()

        thread = threading.Thread(target=read_loop, name="signalsight-frame-reader", daemon=True)
        thread.start()
        self._reader = thread
        return frames, stop, watch

    def _get(self, frames: queue.Queue, watch: _ReadWatch) -> tuple[bool, Any, float] | None:
        """The reader's next item, or None once its read in progress has taken
        ``read_timeout_s`` with nothing left in the queue."""
        while True:
            since = watch.since  # first: whatever was put before this read is queued by now
            try:
                item: tuple[bool, Any, float] = frames.get_nowait()
                return item
            except queue.Empty:
                pass
            if since is not None and self._clock() - since >= self.read_timeout_s:
                return None
            try:
                item = frames.get(timeout=POLL_S)
                return item
            except queue.Empty:
                continue

    def __iter__(self) -> Iterator[Frame]:
        cap, self._cap = self._cap, None
        if cap is None:
            cap = self._open()
            if cap is None:
                cap = self._reopen_with_backoff()
        position = 0  # frames read from a file so far (to resume after a hung read)
        t0: float | None = None
        frames, stop, watch = self._start_reader(cap)
        try:
            while True:
                item = self._get(frames, watch)
                if item is None:
                    log.warning(
                        "no frame from %s for %.1f s: reconnecting",
                        self.shown,
                        self.read_timeout_s,
                    )
                    stop.set()
                    cap = self._reopen_with_backoff()
                    if not self.stream:
                        cap.set(cv2.CAP_PROP_POS_FRAMES, position)
                    frames, stop, watch = self._start_reader(cap)
                    continue
                ok, image, read_at = item
                if not ok or image is None or isinstance(image, Exception):
                    if not self.stream:
                        if position == 0:
                            raise ValueError(
                                f"cannot decode video file {self.shown}: no frame could be read"
                            )
                        return  # the file ended
                    log.warning("stream %s dropped: reconnecting", self.shown)
                    stop.set()
                    cap = self._reopen_with_backoff()
                    frames, stop, watch = self._start_reader(cap)
                    continue
                index = position
                position += 1
                if index % self.every:
                    continue
                if self.stream:
                    t0 = read_at if t0 is None else t0
                    t_s = read_at - t0
                else:
                    t_s = index / self.source_fps
                yield Frame(index, t_s, image)
        finally:
            stop.set()
            # a reader that is not hung ends within one read; let it release its capture before
            # the interpreter exits (a daemon thread killed inside OpenCV aborts the process)
            self._reader.join(timeout=self.read_timeout_s)
