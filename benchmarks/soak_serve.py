"""Benchmark (not a test): a soak of ``signalsight serve --demo`` under read load.

Run::

    python benchmarks/soak_serve.py                      # 10 simulated minutes: 5 min at speed 2
    python benchmarks/soak_serve.py --duration 60 --clients 4     # a short check, about 40 s

Starts ``python -m signalsight serve --demo --speed S --duration D`` on a free loopback port
with a fresh temporary ``--db`` (the paper's rings in SUMO, four synthetic cameras at 5
frames/s through the vision pipeline) and, while its simulation runs to ``D`` seconds:

* an event-stream client (a thread here: ``http.client``, the server-sent events read line by
  line from ``/api/v1/stream?after=0``) records every ``id``, the ``gap`` events and the
  ``state`` updates. Missed updates are the ids from 1 to the last one read that never came
  (a ``gap`` event's ids are among them) plus any id the server still had after the last one
  read; ``gap`` events are counted apart. The target is 0 of both;
* a load generator in a second process (this script's own ``http.client`` load generator, run
  by ``multiprocessing``; no external tool): ``--clients`` threads, each with its own
  keep-alive ``HTTPConnection`` and no think time, loop over a seeded random mix of GET
  ``state``, ``counts?limit=20``, ``events?limit=50``, ``timeline`` and ``cameras/north.jpg``,
  and time each request (sent to body read). It reports requests/s, p50/p95/p99/max latency in
  ms overall and per endpoint, and the non-200 answers (connection errors count as status 0);
* every ``--sample-s`` wall seconds the server's resident memory (``VmRSS`` of
  ``/proc/<pid>/status``) with its simulation time and ``behind_s`` from ``/api/v1/state``.
  RSS at start is the first sample after the warm-up (the first simulated minute; a quarter of
  ``--duration`` when that is shorter), growth is end minus start, and growth per simulated
  minute is the least-squares slope of RSS against simulation time over the samples after the
  warm-up.

It ends when ``state.t_s`` reaches ``D`` (or ``state.finished``), stops the load, the stream
and the server (SIGTERM, then SIGKILL), prints a table and writes ``--out`` (JSON: the figures,
the samples, the command, versions, Python, platform and the seed of the request mix). Exits 1
if updates were missed, requests failed or the run overran ``--max-wall-s``; 2 with a one-line
message (and the tail of the server's stderr) if the server does not start.
"""

from __future__ import annotations

import argparse
import contextlib
import http.client
import json
import math
import multiprocessing as mp
import os
import platform
import random
import shlex
import signal
import socket
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path
from typing import Any

from signalsight import __version__
from signalsight.provenance import PACKAGES, package_versions

HOST = "127.0.0.1"
ENDPOINTS = {
    "state": "/api/v1/state",
    "counts": "/api/v1/counts?limit=20",
    "events": "/api/v1/events?limit=50",
    "timeline": "/api/v1/timeline",
    "camera": "/api/v1/cameras/north.jpg",
}


# -- small helpers -----------------------------------------------------------------------------
def free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind((HOST, 0))
        return int(s.getsockname()[1])


def percentile(ordered: list[float], q: float) -> float:
    """Nearest-rank percentile of an ascending list (``q`` in 0..100)."""
    if not ordered:
        return math.nan
    k = max(0, min(len(ordered) - 1, math.ceil(q / 100.0 * len(ordered)) - 1))
    return ordered[k]


def latency_summary(latencies_ms: list[float], wall_s: float) -> dict[str, Any]:
    ordered = sorted(latencies_ms)
    return {
        "requests": len(ordered),
        "per_s": round(len(ordered) / wall_s, 1) if wall_s > 0 else None,
        "p50_ms": round(percentile(ordered, 50), 2),
        "p95_ms": round(percentile(ordered, 95), 2),
        "p99_ms": round(percentile(ordered, 99), 2),
        "max_ms": round(ordered[-1], 2) if ordered else math.nan,
    }


def slope(xs: list[float], ys: list[float]) -> float | None:
    """Least-squares slope of ``ys`` on ``xs`` (None with fewer than 2 distinct xs)."""
    n = len(xs)
    if n < 2:
        return None
    mx, my = sum(xs) / n, sum(ys) / n
    sxx = sum((x - mx) ** 2 for x in xs)
    if sxx <= 0:
        return None
    return sum((x - mx) * (y - my) for x, y in zip(xs, ys, strict=True)) / sxx


def rss_mb(pid: int) -> tuple[float | None, float | None]:
    """(VmRSS, VmHWM) of ``pid`` in MB, or Nones when it is gone."""
    rss = hwm = None
    try:
        for line in Path(f"/proc/{pid}/status").read_text().splitlines():
            if line.startswith("VmRSS:"):
                rss = int(line.split()[1]) / 1024.0
            elif line.startswith("VmHWM:"):
                hwm = int(line.split()[1]) / 1024.0
    except (OSError, ValueError):
        pass
    return rss, hwm


def get_json(port: int, path: str, timeout: float = 10.0) -> tuple[int, Any]:
    conn = http.client.HTTPConnection(HOST, port, timeout=timeout)
    try:
        conn.request("GET", path)
        resp = conn.getresponse()
        body = resp.read()
        return resp.status, (json.loads(body) if resp.status == 200 else None)
    finally:
        conn.close()


# -- the load generator (a second process) -----------------------------------------------------
def _load_client(
    port: int,
    index: int,
    seed: int,
    stop: Any,
    out: dict[str, list[float]],
    statuses: dict[str, dict[int, int]],
) -> None:
    rng = random.Random(seed * 1000 + index)
    names = list(ENDPOINTS)
    conn: http.client.HTTPConnection | None = None
    while not stop.is_set():
        name = rng.choice(names)
        started = time.perf_counter()
        status = 0
        try:
            if conn is None:
                conn = http.client.HTTPConnection(HOST, port, timeout=30.0)
            conn.request("GET", ENDPOINTS[name])
            resp = conn.getresponse()
            resp.read()
            status = resp.status
            if resp.will_close:
                conn.close()
                conn = None
        except (OSError, http.client.HTTPException):
            if conn is not None:
                conn.close()
            conn = None
            if stop.is_set():
                break
            time.sleep(0.05)  # the server is down or restarting: do not spin
        out[name].append((time.perf_counter() - started) * 1000.0)
        statuses[name][status] = statuses[name].get(status, 0) + 1
    if conn is not None:
        conn.close()


def load_process(port: int, clients: int, seed: int, stop: Any, results: Any) -> None:
    """``clients`` keep-alive threads until ``stop``; puts the summary on ``results``."""
    per_thread = [{name: [] for name in ENDPOINTS} for _ in range(clients)]
    per_status = [{name: {} for name in ENDPOINTS} for _ in range(clients)]
    threads = [
        threading.Thread(
            target=_load_client,
            args=(port, k, seed, stop, per_thread[k], per_status[k]),
            daemon=True,
        )
        for k in range(clients)
    ]
    started = time.perf_counter()
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    wall = time.perf_counter() - started
    everything: list[float] = []
    endpoints: dict[str, Any] = {}
    non_200 = 0
    for name in ENDPOINTS:
        lat = [x for d in per_thread for x in d[name]]
        everything += lat
        codes: dict[int, int] = {}
        for d in per_status:
            for code, n in d[name].items():
                codes[code] = codes.get(code, 0) + n
        bad = sum(n for code, n in codes.items() if code != 200)
        non_200 += bad
        endpoints[name] = {
            "path": ENDPOINTS[name],
            **latency_summary(lat, wall),
            "non_200": bad,
            "statuses": {str(c): n for c, n in sorted(codes.items())},
        }
    results.put(
        {
            "tool": "soak_serve.py's own http.client load generator (one process, "
            f"{clients} threads, keep-alive, no think time)",
            "clients": clients,
            "wall_s": round(wall, 2),
            "overall": {**latency_summary(everything, wall), "non_200": non_200},
            "endpoints": endpoints,
        }
    )


# -- the event-stream reader (a thread here) ---------------------------------------------------
class StreamReader(threading.Thread):
    """Reads ``/api/v1/stream?after=N`` line by line; reconnects from the last id if cut."""

    def __init__(self, port: int) -> None:
        super().__init__(name="sse", daemon=True)
        self.port = port
        self.ids: list[int] = []
        self.kinds: dict[str, int] = {}
        self.gap_events = 0
        self.gap_missed = 0
        self.reconnects = 0
        self.out_of_order = 0
        self.last_state: dict[str, Any] | None = None
        self.last_event_at = time.monotonic()
        self.error: str | None = None
        self._halt = threading.Event()
        self._sock: socket.socket | None = None

    def stop(self) -> None:
        self._halt.set()
        sock = self._sock
        if sock is not None:
            with contextlib.suppress(OSError):
                sock.shutdown(socket.SHUT_RDWR)

    def run(self) -> None:
        while not self._halt.is_set():
            after = self.ids[-1] if self.ids else 0
            try:
                self._read(after)
            except (OSError, http.client.HTTPException, ValueError) as exc:
                if self._halt.is_set():
                    return
                self.error = f"{type(exc).__name__}: {exc}"
            if self._halt.is_set():
                return
            self.reconnects += 1
            time.sleep(0.5)

    def _read(self, after: int) -> None:
        conn = http.client.HTTPConnection(HOST, self.port, timeout=60.0)
        try:
            conn.connect()
            self._sock = conn.sock
            conn.request("GET", f"/api/v1/stream?after={after}")
            resp = conn.getresponse()
            if resp.status != 200:
                raise ValueError(f"stream answered {resp.status}")
            event, data, ident = "message", [], None
            while not self._halt.is_set():
                raw = resp.readline()
                if not raw:
                    raise ValueError("the stream ended")
                line = raw.decode("utf-8").rstrip("\r\n")
                if line == "":
                    if data or ident is not None:
                        self._dispatch(event, "\n".join(data), ident)
                    event, data, ident = "message", [], None
                elif line.startswith(":"):
                    continue
                else:
                    field, _, value = line.partition(":")
                    value = value[1:] if value.startswith(" ") else value
                    if field == "id":
                        ident = int(value)
                    elif field == "event":
                        event = value
                    elif field == "data":
                        data.append(value)
        finally:
            self._sock = None
            conn.close()

    def _dispatch(self, event: str, data: str, ident: int | None) -> None:
        self.last_event_at = time.monotonic()
        self.kinds[event] = self.kinds.get(event, 0) + 1
        if event == "gap":
            self.gap_events += 1
            self.gap_missed += int(json.loads(data).get("missed", 0))
        if ident is not None:
            if self.ids and ident <= self.ids[-1]:
                self.out_of_order += 1
            self.ids.append(ident)
        if event == "state":
            self.last_state = json.loads(data)

    def holes(self) -> int:
        """Ids never read from 1 (the stream starts at ``after=0``) to the last one read."""
        if not self.ids:
            return 0
        return self.ids[-1] - len(set(self.ids))


def unseen_after(port: int, last: int, wait_s: float = 2.0) -> int:
    """How many ids the server sends after ``last`` within ``wait_s`` (0: nothing left)."""
    conn = http.client.HTTPConnection(HOST, port, timeout=wait_s)
    n = 0
    try:
        conn.request("GET", f"/api/v1/stream?after={last}")
        resp = conn.getresponse()
        while True:
            raw = resp.readline()
            if not raw:
                break
            if raw.startswith(b"id:"):
                n += 1
    except (OSError, http.client.HTTPException):
        pass
    finally:
        conn.close()
    return n


# -- the server --------------------------------------------------------------------------------
def start_server(args: argparse.Namespace, port: int, tmp: Path) -> tuple[subprocess.Popen, Path]:
    cmd = [
        sys.executable,
        "-m",
        "signalsight",
        "serve",
        "--demo",
        "--speed",
        str(args.speed),
        "--port",
        str(port),
        "--host",
        HOST,
        "--db",
        str(tmp / "soak.db"),
        "--duration",
        str(args.duration),
    ]
    if args.interval is not None:
        cmd += ["--interval", str(args.interval)]
    log = tmp / "server.log"
    env = {k: v for k, v in os.environ.items() if k not in ("SIGNALSIGHT_TOKEN",)}
    with log.open("wb") as fh:
        proc = subprocess.Popen(
            cmd, stdout=fh, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL, env=env
        )
    return proc, log


def tail(path: Path, lines: int = 15) -> str:
    try:
        return "\n".join(path.read_text(errors="replace").splitlines()[-lines:])
    except OSError:
        return "(no log)"


def wait_ready(proc: subprocess.Popen, port: int, timeout_s: float) -> float:
    """Seconds until ``/api/v1/state`` answers 200; raises RuntimeError on failure."""
    started = time.monotonic()
    while time.monotonic() - started < timeout_s:
        if proc.poll() is not None:
            raise RuntimeError(f"the server exited with status {proc.returncode}")
        try:
            status, _ = get_json(port, "/api/v1/state", timeout=2.0)
            if status == 200:
                return time.monotonic() - started
        except (OSError, http.client.HTTPException):
            pass
        time.sleep(0.25)
    raise RuntimeError(f"/api/v1/state did not answer 200 within {timeout_s:.0f} s")


def stop_server(proc: subprocess.Popen) -> tuple[int | None, str, float]:
    """SIGTERM, then SIGKILL after 20 s: (exit status, how it stopped, seconds it took)."""
    started = time.monotonic()
    how = "had exited"
    if proc.poll() is None:
        how = "SIGTERM"
        proc.send_signal(signal.SIGTERM)
        try:
            proc.wait(timeout=20)
        except subprocess.TimeoutExpired:
            how = "SIGKILL"
            proc.kill()
            proc.wait(timeout=10)
    return proc.returncode, how, time.monotonic() - started


# -- the soak ----------------------------------------------------------------------------------
def soak(args: argparse.Namespace) -> int:
    port = args.port or free_port()
    warmup = min(60.0, args.duration / 4.0) if args.warmup is None else args.warmup
    max_wall = args.max_wall_s or (4.0 * args.duration / max(args.speed, 0.1) + 300.0)
    tmpdir = tempfile.TemporaryDirectory(prefix="soak-serve-")
    tmp = Path(tmpdir.name)
    proc, log = start_server(args, port, tmp)
    try:
        ready_s = wait_ready(proc, port, args.start_timeout_s)
    except RuntimeError as exc:
        _ = stop_server(proc)
        print(f"soak_serve: the server failed to start: {exc}; its log ends:", file=sys.stderr)
        print(tail(log), file=sys.stderr)
        tmpdir.cleanup()
        return 2

    ctx = mp.get_context("spawn")
    stop_load = ctx.Event()
    results = ctx.Queue()
    stream = StreamReader(port)
    stream.start()
    loader = None
    if args.clients > 0:
        loader = ctx.Process(
            target=load_process,
            args=(port, args.clients, args.seed, stop_load, results),
            daemon=True,
        )
        loader.start()
    print(
        f"server pid {proc.pid} on {HOST}:{port} ready in {ready_s:.1f} s; "
        f"{args.clients} load clients (pid {None if loader is None else loader.pid}); soak to "
        f"t = {args.duration:g} s at speed {args.speed:g}",
        flush=True,
    )

    samples: list[dict[str, Any]] = []
    started = time.monotonic()
    next_sample = started
    overran = finished = False
    state_errors = 0
    last_state: dict[str, Any] = {}
    while True:
        now = time.monotonic()
        if proc.poll() is not None:
            print(f"the server exited early with status {proc.returncode}", file=sys.stderr)
            break
        try:
            status, st = get_json(port, "/api/v1/state", timeout=10.0)
            if status == 200 and st:
                last_state = st
            else:
                state_errors += 1
        except (OSError, http.client.HTTPException):
            state_errors += 1
        t_s = float(last_state.get("t_s", 0.0))
        finished = bool(last_state.get("finished")) or t_s >= args.duration - 1e-6
        if now >= next_sample or finished:
            rss, hwm = rss_mb(proc.pid)
            control_pid = (last_state.get("control") or {}).get("pid")
            crss, chwm = rss_mb(control_pid) if control_pid else (None, None)
            samples.append(
                {
                    "wall_s": round(now - started, 2),
                    "t_s": t_s,
                    "rss_mb": None if rss is None else round(rss, 2),
                    "hwm_mb": None if hwm is None else round(hwm, 2),
                    "control_rss_mb": None if crss is None else round(crss, 2),
                    "control_hwm_mb": None if chwm is None else round(chwm, 2),
                    "behind_s": last_state.get("behind_s"),
                }
            )
            next_sample += args.sample_s
            if args.verbose:
                print(
                    f"  t = {t_s:7.1f} s  rss {_fmt(rss)} MB  "
                    f"behind {_fmt(last_state.get('behind_s'), '.2f')} s",
                    flush=True,
                )
        if finished:
            break
        if now - started > max_wall:
            overran = True
            print(f"soak_serve: over --max-wall-s {max_wall:.0f} s at t = {t_s:.1f} s")
            break
        time.sleep(1.0)
    wall = time.monotonic() - started

    # stop the load, let the stream drain, check nothing is left unread, stop the server
    stop_load.set()
    if loader is None:
        load = {"error": "no load (--clients 0)", "overall": {"non_200": 0}}
    else:
        try:
            load = results.get(timeout=60)
        except Exception:  # the load process died: report what we can
            load = {"error": "no result from the load process"}
        loader.join(timeout=10)
        if loader.is_alive():
            loader.kill()
    quiet_until = time.monotonic() + 10.0
    while time.monotonic() < quiet_until and time.monotonic() - stream.last_event_at < 2.0:
        time.sleep(0.2)
    stream.stop()
    stream.join(timeout=5)
    left = unseen_after(port, stream.ids[-1] if stream.ids else 0) if proc.poll() is None else 0
    engine_error = last_state.get("error")
    rc, stopped_by, stop_s = stop_server(proc)
    tmpdir.cleanup()
    health = (last_state.get("health") or {}).get("cameras") or {}
    frames = {name: h.get("frames") for name, h in sorted(health.items())}
    counted = sum((last_state.get("counts_since_start") or {}).values())

    def growth(key: str) -> dict[str, Any]:
        warm = [s for s in samples if s["t_s"] >= warmup and s.get(key) is not None]
        if len(warm) < 2:
            return {"start_mb": None, "end_mb": None, "growth_mb": None, "mb_per_sim_h": None}
        per_min = slope([s["t_s"] / 60.0 for s in warm], [s[key] for s in warm])
        return {
            "start_mb": warm[0][key],
            "end_mb": warm[-1][key],
            "growth_mb": round(warm[-1][key] - warm[0][key], 2),
            "mb_per_sim_h": round(60.0 * per_min, 3),
        }

    warm = [s for s in samples if s["t_s"] >= warmup and s["rss_mb"] is not None]
    if warm:
        start_mb, end_mb = warm[0]["rss_mb"], warm[-1]["rss_mb"]
        per_min = slope([s["t_s"] / 60.0 for s in warm], [s["rss_mb"] for s in warm])
    else:
        start_mb = end_mb = per_min = None
    for s_ in samples:  # the two processes together
        a, b = s_["rss_mb"], s_.get("control_rss_mb")
        s_["total_rss_mb"] = None if a is None or b is None else round(a + b, 2)
    tick = ((last_state.get("control") or {}).get("tick_ms")) or {}
    # the same ticks less the cameras' share (rendering, detecting, tracking, counting)
    control_only = ((last_state.get("control") or {}).get("without_cameras_ms")) or {}
    behind = [s["behind_s"] for s in samples if s["behind_s"] is not None]
    holes = stream.holes()
    missed = holes + left  # a gap event's ids are among the holes: not counted twice
    memory = {
        "warmup_s": warmup,
        "samples_after_warmup": len(warm),
        "rss_start_mb": start_mb,
        "rss_end_mb": end_mb,
        "growth_mb": None if start_mb is None else round(end_mb - start_mb, 2),
        "growth_mb_per_sim_min": None if per_min is None else round(per_min, 3),
        "peak_hwm_mb": max((s["hwm_mb"] or 0.0) for s in samples) if samples else None,
        "api": growth("rss_mb"),
        "control": growth("control_rss_mb"),
        "total": growth("total_rss_mb"),
        "control_peak_hwm_mb": max((s.get("control_hwm_mb") or 0.0) for s in samples)
        if samples
        else None,
    }
    stream_out = {
        "ids_read": len(stream.ids),
        "first_id": stream.ids[0] if stream.ids else None,
        "last_id": stream.ids[-1] if stream.ids else None,
        "holes": holes,
        "gap_events": stream.gap_events,
        "gap_missed": stream.gap_missed,
        "unread_at_end": left,
        "missed": missed,
        "out_of_order": stream.out_of_order,
        "reconnects": stream.reconnects,
        "state_updates": stream.kinds.get("state", 0),
        "kinds": dict(sorted(stream.kinds.items())),
        "last_error": stream.error,
    }
    result = {
        "benchmark": "soak_serve",
        "command": shlex.join(["python", *sys.argv]),
        "versions": {
            **package_versions((*PACKAGES, "fastapi", "uvicorn")),
            "signalsight": __version__,
        },
        "python": platform.python_version(),
        "platform": platform.platform(),
        "cpus": os.cpu_count(),
        "seed": args.seed,
        "config": {
            "speed": args.speed,
            "duration_s": args.duration,
            "clients": args.clients,
            "interval_s": args.interval,
            "sample_s": args.sample_s,
            "port": port,
        },
        "server": {
            "ready_s": round(ready_s, 2),
            "exit_status": rc,
            "stopped_by": stopped_by,
            "stop_s": round(stop_s, 2),
            "camera_frames": frames,
            "vehicles_counted": counted,
            "engine_error": engine_error,
            "final_t_s": last_state.get("t_s"),
            "finished": bool(last_state.get("finished")),
            "state_poll_errors": state_errors,
        },
        "wall_s": round(wall, 2),
        "sim_per_wall": round(float(last_state.get("t_s", 0.0)) / wall, 3) if wall > 0 else None,
        "behind_s": {
            "max": max(behind) if behind else None,
            "mean": round(sum(behind) / len(behind), 2) if behind else None,
        },
        "overran": overran,
        "control_tick_ms": tick,
        "control_tick_without_cameras_ms": control_only,
        "targets": {
            "speed_within_5pct": None
            if args.speed <= 0 or wall <= 0
            else abs(float(last_state.get("t_s", 0.0)) / wall / args.speed - 1.0) <= 0.05,
            "tick_p99_le_50ms": None if tick.get("p99_ms") is None else tick["p99_ms"] <= 50.0,
            "read_p99_le_50ms": None
            if "p99_ms" not in load.get("overall", {})
            else load["overall"]["p99_ms"] <= 50.0,
        },
        "load": load,
        "stream": stream_out,
        "memory": memory,
        "samples": samples,
    }
    report(result)
    Path(args.out).write_text(json.dumps(result, indent=2) + "\n", encoding="utf-8")
    print(f"wrote {args.out}")
    bad_requests = load.get("overall", {}).get("non_200", 1) if "overall" in load else 1
    ok = (
        missed == 0
        and stream.gap_events == 0
        and not overran
        and bad_requests == 0
        and not engine_error
        and finished
    )
    return 0 if ok else 1


def _fmt(x: Any, spec: str = ".1f") -> str:
    return "-" if x is None or (isinstance(x, float) and math.isnan(x)) else format(x, spec)


def report(r: dict[str, Any]) -> None:
    c, s, m, load = r["config"], r["stream"], r["memory"], r["load"]
    print()
    print(
        f"soak: t = {_fmt(r['server']['final_t_s'], 'g')} s simulated in {r['wall_s']:.1f} s "
        f"wall at --speed {c['speed']:g} ({_fmt(r['sim_per_wall'], '.2f')} sim s per wall s); "
        f"behind_s max {_fmt(r['behind_s']['max'], '.2f')}, "
        f"mean {_fmt(r['behind_s']['mean'], '.2f')}; {r['cpus']} CPUs"
    )
    sv = r["server"]
    print(
        f"server: cameras' frames {sv['camera_frames']}, {sv['vehicles_counted']} vehicles "
        f"counted; stopped by {sv['stopped_by']} in {sv['stop_s']:.1f} s (status "
        f"{sv['exit_status']}); engine error: {sv['engine_error']}"
    )
    if "tool" in load:
        print(f"load: {load['tool']}, {load['wall_s']:.1f} s")
        print(
            f"  {'endpoint':<10}{'requests':>9}{'req/s':>8}{'p50 ms':>9}{'p95 ms':>9}"
            f"{'p99 ms':>9}{'max ms':>9}{'non-200':>9}"
        )
        rows = [*load["endpoints"].items(), ("all", load["overall"])]
        for name, e in rows:
            print(
                f"  {name:<10}{e['requests']:>9}{_fmt(e['per_s']):>8}{_fmt(e['p50_ms']):>9}"
                f"{_fmt(e['p95_ms']):>9}{_fmt(e['p99_ms']):>9}{_fmt(e['max_ms']):>9}"
                f"{e['non_200']:>9}"
            )
    else:
        print(f"load: {load.get('error')}")
    print(
        f"stream: {s['ids_read']} ids (last {s['last_id']}), {s['state_updates']} state updates, "
        f"missed {s['missed']} (holes {s['holes']}, unread at end {s['unread_at_end']}), "
        f"{s['gap_events']} gap events ({s['gap_missed']} ids), "
        f"{s['reconnects']} reconnects; target 0 missed"
    )
    print(
        f"memory (server VmRSS, after {m['warmup_s']:g} s simulated warm-up, "
        f"{m['samples_after_warmup']} samples): start {_fmt(m['rss_start_mb'])} MB, "
        f"end {_fmt(m['rss_end_mb'])} MB, growth {_fmt(m['growth_mb'])} MB, "
        f"{_fmt(m['growth_mb_per_sim_min'], '.3f')} MB per simulated minute (least squares); "
        f"peak {_fmt(m['peak_hwm_mb'])} MB"
    )
    for who in ("api", "control", "total"):
        g = m[who]
        print(
            f"  {who:<8} RSS {_fmt(g['start_mb'])} -> {_fmt(g['end_mb'])} MB "
            f"({_fmt(g['growth_mb'])} MB), {_fmt(g['mb_per_sim_h'], '.2f')} MB per simulated hour"
        )
    t, tg = r["control_tick_ms"], r["targets"]
    w = r.get("control_tick_without_cameras_ms") or {}
    print(
        f"targets: speed {_fmt(r['sim_per_wall'], '.2f')}x of {c['speed']:g}x "
        f"(within 5 %: {tg['speed_within_5pct']}); control tick p50 {_fmt(t.get('p50_ms'))} ms, "
        f"p99 {_fmt(t.get('p99_ms'))} ms, max {_fmt(t.get('max_ms'))} ms over {t.get('n')} ticks "
        f"(p99 <= 50 ms: {tg['tick_p99_le_50ms']}); without the cameras p50 "
        f"{_fmt(w.get('p50_ms'))} ms, p99 {_fmt(w.get('p99_ms'))} ms; read p99 "
        f"{_fmt(r['load'].get('overall', {}).get('p99_ms'))} ms (<= 50 ms: "
        f"{tg['read_p99_le_50ms']})"
    )


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument(
        "--speed", type=float, default=2.0, help="serve --speed (default 2; 0: flat out)"
    )
    ap.add_argument("--duration", type=float, default=600.0, help="simulated seconds (default 600)")
    ap.add_argument(
        "--clients", type=int, default=8, help="load threads (default 8; 0: no load, a baseline)"
    )
    ap.add_argument("--out", default="soak_serve.json", help="the JSON written")
    ap.add_argument("--port", type=int, default=0, help="server port (0: a free one)")
    ap.add_argument("--interval", type=float, default=None, help="serve --interval (s)")
    ap.add_argument("--seed", type=int, default=0, help="seed of the request mix")
    ap.add_argument("--sample-s", type=float, default=5.0, help="memory sample period (wall s)")
    ap.add_argument(
        "--warmup",
        type=float,
        default=None,
        help="simulated s left out of the memory figures (default min(60, duration/4))",
    )
    ap.add_argument("--start-timeout-s", type=float, default=180.0)
    ap.add_argument(
        "--max-wall-s",
        type=float,
        default=None,
        help="give up after this long (default 4 x duration / speed + 300)",
    )
    ap.add_argument("--verbose", action="store_true", help="print each memory sample")
    args = ap.parse_args(argv)
    if args.clients < 0 or args.duration <= 0 or args.speed < 0:
        ap.error("expected --clients >= 0 (0: no load), --duration > 0 and --speed >= 0")
    return soak(args)


if __name__ == "__main__":
    raise SystemExit(main())
