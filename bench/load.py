"""The live server under load: 20 websocket viewers and 100 REST requests a second for a minute.

Starts the real server (`serve`) in a subprocess on free loopback ports with a history of its
own, starts a run on a bundled map, and measures its real-time factor alone. Then it starts the
same run again and, for `--seconds`, keeps 20 websocket viewers on /api/events (5 of them never
read: the server must drop their messages, not slow down; they run in a process of their own,
as other clients would) and sends 100 requests a second on a
fixed schedule: reads (GET /api/runs/{id}, /api/runs/current, /api/health, /api/fmea, the
interventions, the run's events) and writes (anomalies placed on the route, fake detections,
acknowledgements of the interventions the run raises), each a same-origin JSON request as the
dashboard sends.

Reports errors (a transport error, a timeout, a 5xx or a status the endpoint does not
document: target 0), REST p50 / p99 latency (target p99 <= 50 ms), the real-time factor under
load against alone (target within 20 %) and the server's RSS at the start and the end of the
load, sampled every second (target flat: reported with its slope over the second half).
Refusals the API documents (409 limit reached, 422 no place left on the route) are counted
apart: the run fills up as the load goes on.

    python bench/load.py [--seconds S] [--map NAME] [--speed X] [--rate R] [--json]

Prints a table; with --json the last stdout line is one JSON object {"results": [...]}.
"""

from __future__ import annotations

import argparse
import collections
import gc
import json
import multiprocessing
import os
import queue
import statistics
import subprocess
import tempfile
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import httpx
from live_server import percentile, start_server
from websockets.sync.client import connect

VIEWERS, SILENT_VIEWERS = 20, 5
WORKERS = 16
"""Client threads sending the schedule: enough that a slow answer delays no later request."""

# One second of requests, as (weight, name); `name` picks the request in `Load.request`.
MIX = (
    (30, "GET /api/runs/{id}"),
    (15, "GET /api/runs/current"),
    (20, "GET /api/health"),
    (10, "GET /api/fmea"),
    (10, "GET /api/runs/current/interventions"),
    (5, "GET /api/runs/{id}/events"),
    (4, "POST /api/interventions/{id}/ack"),
    (3, "POST /api/runs/current/anomalies"),
    (3, "POST /api/runs/current/detections"),
)
EXPECTED = {
    "POST /api/interventions/{id}/ack": {200, 404, 409},
    "POST /api/runs/current/anomalies": {201, 409, 422},
    "POST /api/runs/current/detections": {202, 409},
}
"""Statuses a write may answer under this load besides 200: the run fills up with anomalies
(409 at the limit, 422 with no place left on the route), an acknowledgement races another."""
ANOMALIES = ({"type": "flip"}, {"type": "doorway"}, {"type": "flip"})
"""Flips (acknowledged by the load) and thresholds placed on the route; no cables, whose
physics slows the simulation itself and would hide what the load does to it."""
CAUSES = ("doorway_boundary", "wheels_off_ground")


def rss_mib(pid: int, field: str = "VmRSS") -> float:
    """A process's resident memory from /proc, MiB: VmRSS (all of it) or RssAnon (its heap and
    stacks, without the pages of files such as shared libraries it has touched so far)."""
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith(f"{field}:"):
            return int(line.split()[1]) / 1024
    return float("nan")


def slope_per_minute(points: list[tuple[float, float]]) -> float:
    """Least-squares slope of (seconds, MiB) points, in MiB per minute."""
    if len(points) < 2:
        return float("nan")
    ts = [t for t, _ in points]
    ms = [m for _, m in points]
    t_mean, m_mean = statistics.fmean(ts), statistics.fmean(ms)
    spread = sum((t - t_mean) ** 2 for t in ts)
    if spread == 0:
        return float("nan")
    return 60 * sum((t - t_mean) * (m - m_mean) for t, m in zip(ts, ms, strict=True)) / spread


def start_run(client: httpx.Client, base: str, map_name: str, speed: str) -> str:
    body = {"map": map_name, "seed": 0, "speed": "max" if speed == "max" else float(speed)}
    answer = client.post("/api/runs", json=body, headers={"Origin": base})
    answer.raise_for_status()
    return str(answer.json()["id"])


def sim_time(client: httpx.Client) -> tuple[float, float, str]:
    snap = client.get("/api/runs/current").json()
    return float(snap["sim_time"]), time.perf_counter(), str(snap["state"])


def real_time_factor(samples: list[tuple[float, float, str]]) -> float:
    """Sim seconds per wall second between the first sample and the last one taken while the
    run still went (a run that ended stops its clock)."""
    going = [s for s in samples if s[2] not in ("docked", "error")] or samples
    first, last = samples[0], going[-1]
    return (last[0] - first[0]) / max(1e-9, last[1] - first[1])


class Viewers:
    """Websocket clients on /api/events: `readers` read every message, the rest never read."""

    def __init__(self, base: str, readers: int, silent: int) -> None:
        self.url = base.replace("http://", "ws://") + "/api/events"
        self.origin = base
        self.stop = threading.Event()
        self.received = [0] * readers
        self.failures: list[str] = []
        self.threads = [
            threading.Thread(target=self._read, args=(i,), daemon=True) for i in range(readers)
        ] + [threading.Thread(target=self._hold, daemon=True) for _ in range(silent)]

    def _read(self, index: int) -> None:
        try:
            with connect(self.url, origin=self.origin) as ws:  # type: ignore[arg-type]
                while not self.stop.is_set():
                    try:
                        ws.recv(timeout=0.5)
                        self.received[index] += 1
                    except TimeoutError:
                        continue
        except Exception as exc:
            self.failures.append(f"reader {index}: {type(exc).__name__}: {exc}")

    def _hold(self) -> None:
        try:
            # No keepalive: a client that never reads would time its own pings out and leave,
            # and the server is to be shown holding it, its queue full, for the whole load.
            with connect(self.url, origin=self.origin, ping_interval=None):  # type: ignore[arg-type]
                self.stop.wait()
        except Exception as exc:
            self.failures.append(f"silent viewer: {type(exc).__name__}: {exc}")

    def run(self, stop: Any, report: Any) -> None:
        for t in self.threads:
            t.start()
        stop.wait()
        self.stop.set()
        for t in self.threads:
            t.join(timeout=5)
        report.put((sum(self.received), self.failures))


def _viewers_main(base: str, readers: int, silent: int, stop: Any, report: Any) -> None:
    Viewers(base, readers, silent).run(stop, report)


class ViewerProcess:
    """The viewers in a process of their own: they are other clients (browsers), and their
    threads reading snapshots must not hold up the REST client's clock in this interpreter."""

    def __init__(self, base: str, readers: int, silent: int) -> None:
        context = multiprocessing.get_context("spawn")
        self._stop, self._report = context.Event(), context.Queue()
        self._process = context.Process(
            target=_viewers_main, args=(base, readers, silent, self._stop, self._report)
        )
        self.received = 0
        self.failures: list[str] = []

    def __enter__(self) -> ViewerProcess:
        self._process.start()
        time.sleep(2.0)  # connected and reading before the load starts
        return self

    def __exit__(self, *exc: object) -> None:
        self._stop.set()
        try:
            self.received, self.failures = self._report.get(timeout=30)
        except queue.Empty:
            self.failures = ["the viewers' process did not report"]
        self._process.join(timeout=10)


class Load:
    """Sends the MIX at `rate` requests a second from WORKERS threads and records each answer."""

    def __init__(self, base: str, run_id: str, rate: float) -> None:
        self.base, self.run_id, self.rate = base, run_id, rate
        self.schedule = [name for weight, name in MIX for _ in range(weight)]
        # Spread each kind of request over the second instead of sending them in bursts.
        self.schedule = [self.schedule[(i * 37) % len(self.schedule)]
                         for i in range(len(self.schedule))]  # fmt: skip
        self.latencies: dict[str, list[float]] = collections.defaultdict(list)
        self.statuses: collections.Counter[tuple[str, int]] = collections.Counter()
        self.errors: list[str] = []
        self.late = 0
        self._pending: list[str] = []
        self._lock = threading.Lock()
        self._jobs: queue.Queue[str | None] = queue.Queue()

    def request(self, client: httpx.Client, name: str) -> httpx.Response:
        headers = {"Origin": self.base}
        if name == "GET /api/runs/{id}":
            return client.get(f"/api/runs/{self.run_id}")
        if name == "GET /api/runs/{id}/events":
            return client.get(f"/api/runs/{self.run_id}/events", params={"limit": 50})
        if name == "GET /api/runs/current/interventions":
            answer = client.get("/api/runs/current/interventions")
            if answer.status_code == 200:
                pending = [str(i["id"]) for i in answer.json() if not i["acknowledged"]]
                with self._lock:
                    self._pending = pending
            return answer
        if name == "POST /api/interventions/{id}/ack":
            with self._lock:
                target = self._pending.pop(0) if self._pending else "0"
            return client.post(f"/api/interventions/{target}/ack", headers=headers)
        if name == "POST /api/runs/current/anomalies":
            body = ANOMALIES[len(self.latencies[name]) % len(ANOMALIES)]
            return client.post("/api/runs/current/anomalies", json=body, headers=headers)
        if name == "POST /api/runs/current/detections":
            body = {"cause": CAUSES[len(self.latencies[name]) % len(CAUSES)]}
            return client.post("/api/runs/current/detections", json=body, headers=headers)
        return client.get(name.split(" ", 1)[1])

    def _work(self) -> None:
        with httpx.Client(base_url=self.base, timeout=10) as client:
            while (name := self._jobs.get()) is not None:
                t = time.perf_counter()
                try:
                    answer = self.request(client, name)
                except httpx.HTTPError as exc:
                    self.errors.append(f"{name}: {type(exc).__name__}: {exc}")
                    continue
                ms = (time.perf_counter() - t) * 1000
                with self._lock:
                    self.latencies[name].append(ms)
                    self.statuses[(name, answer.status_code)] += 1
                if answer.status_code not in EXPECTED.get(name, {200}):
                    self.errors.append(f"{name}: {answer.status_code} {answer.text[:160]}")

    def run(
        self, seconds: float, sample: list[tuple[float, float, str]], rss: Callable[[], None]
    ) -> None:
        workers = [threading.Thread(target=self._work, daemon=True) for _ in range(WORKERS)]
        for w in workers:
            w.start()
        t0 = time.perf_counter()
        total = int(seconds * self.rate)
        with httpx.Client(base_url=self.base, timeout=10) as probe:
            next_sample = t0
            for i in range(total):
                due = t0 + i / self.rate
                now = time.perf_counter()
                if now >= next_sample:
                    sample.append(sim_time(probe))
                    rss()
                    next_sample += 1.0
                if due > now:
                    time.sleep(due - now)
                elif now - due > 0.05:
                    self.late += 1  # the client fell behind its schedule
                self._jobs.put(self.schedule[i % len(self.schedule)])
            for _ in workers:
                self._jobs.put(None)
            for w in workers:
                w.join(timeout=30)
            sample.append(sim_time(probe))


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=60.0, help="length of the load")
    parser.add_argument("--map", default="bookstore", help="the bundled map whose run is longest")
    parser.add_argument("--speed", default="20", help="run pace: 1..50 x real time, or max")
    parser.add_argument("--rate", type=float, default=100.0, help="REST requests per second")
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args()

    # This process measures: its own full collections would show as the server's latency.
    gc.collect()
    gc.freeze()
    history = tempfile.TemporaryDirectory(prefix="vacuum-load-")
    env = dict(os.environ, VACUUM_DATA_DIR=history.name)
    proc, base = start_server(args.map, env=env, stderr=subprocess.PIPE)
    try:
        with httpx.Client(base_url=base, timeout=30) as client:
            start_run(client, base, args.map, args.speed)
            time.sleep(1.0)
            alone = [sim_time(client)]
            for _ in range(int(min(15.0, max(3.0, args.seconds / 4)))):
                time.sleep(1.0)
                alone.append(sim_time(client))
            rtf_alone = real_time_factor(alone)
            run_id = start_run(client, base, args.map, args.speed)
            time.sleep(1.0)
            load = Load(base, run_id, args.rate)
            loaded: list[tuple[float, float, str]] = []
            rss: list[tuple[float, float]] = []
            anon: list[tuple[float, float]] = []
            t_load = time.perf_counter()

            def sample_rss() -> None:
                t = time.perf_counter() - t_load
                rss.append((t, rss_mib(proc.pid)))
                anon.append((t, rss_mib(proc.pid, "RssAnon")))

            sample_rss()
            with ViewerProcess(base, VIEWERS - SILENT_VIEWERS, SILENT_VIEWERS) as viewers:
                load.run(args.seconds, loaded, sample_rss)
            messages = viewers.received
            sample_rss()
            rtf_loaded = real_time_factor(loaded)
            final = client.get(f"/api/runs/{run_id}").json()
    finally:
        proc.terminate()
        try:
            proc.wait(timeout=15)
        except subprocess.TimeoutExpired:
            proc.kill()
        history.cleanup()

    every = [v for values in load.latencies.values() for v in values]
    errors = len(load.errors) + len(viewers.failures)
    change = (rtf_loaded - rtf_alone) / rtf_alone if rtf_alone else float("nan")
    results: list[dict] = [
        {"name": "errors", "value": errors, "target": 0},
        {"name": "requests", "value": len(every), "late_sends": load.late},
        {"name": "rtf_alone", "value": round(rtf_alone, 2), "unit": "x"},
        {
            "name": "rtf_under_load",
            "value": round(rtf_loaded, 2),
            "unit": "x",
            "change": round(change, 3),
            "target_change": -0.2,
        },
        {"name": "rss_start_mib", "value": round(rss[0][1], 1)},
        {"name": "rss_end_mib", "value": round(rss[-1][1], 1)},
        {"name": "rss_max_mib", "value": round(max(m for _, m in rss), 1)},
        {
            "name": "rss_slope_second_half",
            "value": round(slope_per_minute(rss[len(rss) // 2 :]), 2),
            "unit": "MiB/min",
        },
        {"name": "rss_every_10s", "value": [round(m, 1) for t, m in rss[::10]], "unit": "MiB"},
        {
            "name": "rss_anon_slope_second_half",
            "value": round(slope_per_minute(anon[len(anon) // 2 :]), 2),
            "unit": "MiB/min",
            "start": round(anon[0][1], 1),
            "end": round(anon[-1][1], 1),
        },
        {
            "name": "websocket_messages",
            "value": messages,
            "readers": VIEWERS - SILENT_VIEWERS,
            "silent": SILENT_VIEWERS,
        },
        {"name": "run_at_end", "state": final["state"], "sim_time": final.get("sim_time")},
    ]
    for name, values in sorted(load.latencies.items()) + [("all", every)]:
        statuses = {str(code): n for (n_, code), n in sorted(load.statuses.items()) if n_ == name}
        results.append({"name": name, "n": len(values),
                        "p50_ms": round(statistics.median(values), 2),
                        "p99_ms": round(percentile(values, 0.99), 2),
                        "target_p99_ms": 50, "statuses": statuses})  # fmt: skip

    print(f"map {args.map} at speed {args.speed}, {args.seconds:.0f} s of {args.rate:.0f} "
          f"requests/s with {VIEWERS} websocket viewers ({SILENT_VIEWERS} never reading; "
          f"{messages} messages read)")  # fmt: skip
    print(f"errors {errors} (target 0); sends behind schedule {load.late}")
    print(f"real-time factor: {rtf_alone:.1f}x alone, {rtf_loaded:.1f}x under load "
          f"({change:+.1%}, target within -20 %)")  # fmt: skip
    print(f"server RSS: {rss[0][1]:.1f} MiB at the start of the load, {rss[-1][1]:.1f} MiB at "
          f"the end, {slope_per_minute(rss[len(rss) // 2 :]):+.2f} MiB/min over its second half; "
          f"every 10 s: {' '.join(f'{m:.1f}' for _, m in rss[::10])}")  # fmt: skip
    anon_slope = slope_per_minute(anon[len(anon) // 2 :])
    print(f"of which anonymous (heap, not file pages): {anon[0][1]:.1f} -> {anon[-1][1]:.1f} MiB, "
          f"{anon_slope:+.2f} MiB/min over the second half")  # fmt: skip
    print(f"{'request':38} {'n':>6} {'p50 ms':>8} {'p99 ms':>8}  statuses")
    for row in results:
        if "p50_ms" in row:
            codes = " ".join(f"{k}:{v}" for k, v in row["statuses"].items())
            print(f"{row['name']:38} {row['n']:>6} {row['p50_ms']:>8.2f} {row['p99_ms']:>8.2f}  "
                  f"{codes}")  # fmt: skip
    for line in (load.errors + viewers.failures)[:10]:
        print(f"error: {line}")
    if args.json:
        print(json.dumps({"results": results}))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
