"""REST latency under load, and the run's real-time factor with and without websocket viewers.

Starts the real server (`serve` subcommand) in a subprocess on free ports, runs the default map
flat out ("max"), and measures:

- the real-time factor (sim seconds per wall second) of a run with no websocket client;
- the same with 10 websocket viewers reading /api/events;
- REST p50/p99 latency of GET /api/runs/current, /api/runs/current/tree, /api/health and
  /api/maps while the run goes flat out with the 10 viewers (target p99 <= 20 ms).

Prints a table; with --json the last stdout line is one JSON object {"results": [...]}.
"""

from __future__ import annotations

import argparse
import json
import statistics
import threading
import time

import httpx
from live_server import percentile, start_server
from websockets.sync.client import connect

ENDPOINTS = ("/api/runs/current", "/api/runs/current/tree", "/api/health", "/api/maps")


def real_time_factor(client: httpx.Client, seconds: float) -> float:
    """Sim seconds per wall second of the current run over `seconds` (after a short warm-up)."""
    time.sleep(0.5)
    s0, t0 = client.get("/api/runs/current").json()["sim_time"], time.perf_counter()
    time.sleep(seconds)
    s1, t1 = client.get("/api/runs/current").json()["sim_time"], time.perf_counter()
    return (s1 - s0) / (t1 - t0)


class Viewers:
    """N websocket clients reading every message in their own threads."""

    def __init__(self, base: str, count: int) -> None:
        self.url = base.replace("http://", "ws://") + "/api/events"
        self.stop = threading.Event()
        self.received = [0] * count
        self.threads = [threading.Thread(target=self._read, args=(i,)) for i in range(count)]

    def _read(self, index: int) -> None:
        with connect(self.url) as ws:
            while not self.stop.is_set():
                try:
                    ws.recv(timeout=0.5)
                    self.received[index] += 1
                except TimeoutError:
                    continue

    def __enter__(self) -> Viewers:
        for t in self.threads:
            t.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop.set()
        for t in self.threads:
            t.join(timeout=5)


def latencies(client: httpx.Client, seconds: float) -> dict[str, list[float]]:
    out: dict[str, list[float]] = {e: [] for e in ENDPOINTS}
    end = time.perf_counter() + seconds
    while time.perf_counter() < end:
        for endpoint in ENDPOINTS:
            t = time.perf_counter()
            client.get(endpoint).raise_for_status()
            out[endpoint].append((time.perf_counter() - t) * 1000)
    return out


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--json", action="store_true")
    parser.add_argument("--map", default="bookstore", help="the largest bundled map runs longest")
    parser.add_argument("--seconds", type=float, default=5.0, help="length of each measurement")
    parser.add_argument("--viewers", type=int, default=10)
    args = parser.parse_args()

    proc, base = start_server(args.map, "--speed", "max")
    results = []
    try:
        with httpx.Client(base_url=base, timeout=30) as client:
            client.post("/api/runs", json={"speed": "max", "seed": 0}).raise_for_status()
            rtf_alone = real_time_factor(client, args.seconds)
            states = [client.get("/api/runs/current").json()["state"]]
            client.post("/api/runs", json={"speed": "max", "seed": 0}).raise_for_status()
            with Viewers(base, args.viewers) as viewers:
                rtf_viewed = real_time_factor(client, args.seconds)
                timings = latencies(client, args.seconds)
                messages = sum(viewers.received)
            states.append(client.get("/api/runs/current").json()["state"])
    finally:
        proc.terminate()
        proc.wait(timeout=10)

    every = [v for values in timings.values() for v in values]
    results.append({"name": "rtf_no_viewers", "value": round(rtf_alone, 1), "unit": "x"})
    results.append(
        {"name": f"rtf_{args.viewers}_viewers", "value": round(rtf_viewed, 1), "unit": "x"}
    )
    for endpoint, values in [*timings.items(), ("all", every)]:
        results.append(
            {
                "name": f"GET {endpoint}",
                "n": len(values),
                "p50_ms": round(statistics.median(values), 2),
                "p99_ms": round(percentile(values, 0.99), 2),
                "target_p99_ms": 20,
            }
        )
    results.append({"name": "websocket_messages", "value": messages, "unit": "messages"})
    results.append({"name": "run_states_after_phases", "value": states})

    print(f"map {args.map}, run at max speed, {args.viewers} websocket viewers ({messages} "
          f"messages); run states at the end of each phase: {', '.join(states)}")  # fmt: skip
    print(f"real-time factor: {rtf_alone:.1f}x without viewers, {rtf_viewed:.1f}x with")
    print(f"{'endpoint':32} {'n':>6} {'p50 ms':>8} {'p99 ms':>8}")
    for row in results:
        if "p50_ms" in row:
            print(f"{row['name']:32} {row['n']:>6} {row['p50_ms']:>8.2f} {row['p99_ms']:>8.2f}")
    if args.json:
        print(json.dumps({"results": results}))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
