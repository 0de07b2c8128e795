"""WS /api/events: every pipeline event as JSON, plus the run snapshot at 5-10 Hz.

One `EventHub` per app fans messages out to every connected client. Events arrive on the run
owner's thread; the hub hands them to the event loop with `call_soon_threadsafe`, so the owner
never waits on a socket. Each message is serialised once for all clients, and each client has a
queue bounded in bytes (`VACUUM_WS_QUEUE_BYTES`; a snapshot of a large map weighs far more
than an event): a client that cannot keep up loses its oldest messages rather than slowing the
run, the other clients or the server's memory. At most `VACUUM_MAX_WS_CLIENTS` clients are
served at once; one more is closed with code 1013 (try again later).

Messages are objects with a `type`: "snapshot" (`data` is a RunSnapshot), "hello" (sent on
connect: the current snapshot or null), "dropped" (`data.count` messages were lost by this
slow client), or a pipeline event type such as "detection", "fmea_match", "intervention".
"""

from __future__ import annotations

import asyncio
import contextlib
import json
import logging
import time
from collections.abc import Callable
from typing import Any, Protocol

from fastapi import APIRouter, WebSocket, WebSocketDisconnect

log = logging.getLogger(__name__)

router = APIRouter()

TRY_AGAIN_LATER = 1013
"""Close code for a client over the limit (RFC 6455's registry: try again later)."""


class EventSource(Protocol):
    """What the hub needs from the run service."""

    def subscribe(self, callback: Callable[[dict[str, Any]], None]) -> Callable[[], None]:
        """Call `callback(event)` for every event, from any thread; returns an unsubscribe."""
        ...

    def snapshot_message(self) -> dict[str, Any] | None:
        """The latest snapshot as JSON-ready data with a "version" key, or None (no run)."""
        ...


class _Client:
    """One client's queue of serialised messages, at most `max_bytes` of them (the newest
    message always stays, even when it alone is larger)."""

    def __init__(self, max_bytes: int) -> None:
        self.queue: asyncio.Queue[str] = asyncio.Queue()
        self.max_bytes = max_bytes
        self.queued_bytes = 0
        self.dropped = 0

    def offer(self, text: str) -> None:
        # json.dumps escapes to ASCII, so characters are bytes.
        while self.queued_bytes + len(text) > self.max_bytes and not self.queue.empty():
            self.queued_bytes -= len(self.queue.get_nowait())
            self.dropped += 1
        self.queue.put_nowait(text)
        self.queued_bytes += len(text)

    async def take(self) -> str:
        text = await self.queue.get()
        self.queued_bytes -= len(text)
        return text


class EventHub:
    """Fans events and periodic snapshots out to websocket clients (one per app)."""

    def __init__(
        self,
        source: EventSource,
        *,
        snapshot_hz: float,
        max_clients: int = 50,
        queue_bytes: int = 1024 * 1024,
    ) -> None:
        self._source = source
        self._period = 1.0 / snapshot_hz
        self._max_clients = max_clients
        self._queue_bytes = queue_bytes
        self._clients: set[_Client] = set()
        self._loop: asyncio.AbstractEventLoop | None = None
        self._unsubscribe: Callable[[], None] | None = None
        self._task: asyncio.Task[None] | None = None
        self._last_version: object = None
        self._closing: asyncio.Event | None = None

    @property
    def client_count(self) -> int:
        return len(self._clients)

    async def start(self) -> None:
        self._loop = asyncio.get_running_loop()
        self._closing = asyncio.Event()
        self._unsubscribe = self._source.subscribe(self._on_event)
        self._task = asyncio.create_task(self._snapshot_loop(), name="snapshot-fanout")

    async def stop(self) -> None:
        """Stop the fan-out and end every client's connection (so shutdown never waits)."""
        if self._closing is not None:
            self._closing.set()
        if self._unsubscribe is not None:
            self._unsubscribe()
            self._unsubscribe = None
        if self._task is not None:
            self._task.cancel()
            with contextlib.suppress(asyncio.CancelledError):
                await self._task
            self._task = None

    # -- producers ---------------------------------------------------------------------------
    def _on_event(self, event: dict[str, Any]) -> None:
        """Runs on the owner thread: serialise there, hand over to the loop."""
        loop = self._loop
        if loop is None or loop.is_closed():
            return
        text = json.dumps(event, separators=(",", ":"))
        with contextlib.suppress(RuntimeError):  # the loop closed between the check and here
            loop.call_soon_threadsafe(self._fanout, text)

    def _fanout(self, text: str) -> None:
        for client in self._clients:
            client.offer(text)

    async def _snapshot_loop(self) -> None:
        while True:
            await asyncio.sleep(self._period)
            if not self._clients:
                continue
            try:
                message = self._source.snapshot_message()
            except Exception:  # a broken snapshot must not kill the fan-out for good
                log.exception("snapshot for websocket clients failed")
                continue
            if message is None or message.get("version") == self._last_version:
                continue
            self._last_version = message.get("version")
            self._fanout(json.dumps(_envelope("snapshot", message), separators=(",", ":")))

    # -- one client --------------------------------------------------------------------------
    async def serve(self, websocket: WebSocket) -> None:
        await websocket.accept()
        if len(self._clients) >= self._max_clients:
            # Accepted first: a close code can only be sent on an open connection.
            await websocket.close(code=TRY_AGAIN_LATER, reason="too many clients")
            return
        client = _Client(self._queue_bytes)
        self._clients.add(client)
        try:
            hello = self._source.snapshot_message()
            await websocket.send_text(json.dumps(_envelope("hello", hello)))
            # The client never has to talk, but reading is how a disconnect is noticed.
            reader = asyncio.create_task(_drain(websocket))
            assert self._closing is not None, "EventHub.start() was not awaited"
            closing = asyncio.create_task(self._closing.wait())
            while not reader.done() and not closing.done():
                getter = asyncio.create_task(client.take())
                done, _ = await asyncio.wait(
                    {getter, reader, closing}, return_when=asyncio.FIRST_COMPLETED
                )
                if getter not in done:
                    getter.cancel()
                    break
                if client.dropped:
                    lost, client.dropped = client.dropped, 0
                    await websocket.send_text(json.dumps(_envelope("dropped", {"count": lost})))
                await websocket.send_text(getter.result())
            reader.cancel()
            closing.cancel()
            if self._closing.is_set():
                await websocket.close(code=1001)  # going away: the server shuts down
        except (WebSocketDisconnect, RuntimeError):
            pass  # the client went away mid-send
        finally:
            self._clients.discard(client)


def _envelope(kind: str, data: dict[str, Any] | None) -> dict[str, Any]:
    run_id = data.get("id") if data else None
    sim_time = data.get("sim_time", 0.0) if data else 0.0
    payload = None if data is None else {k: v for k, v in data.items() if k != "version"}
    return {
        "type": kind,
        "run_id": run_id,
        "sim_time": sim_time,
        "wall_time": time.time(),
        "data": payload,
    }


async def _drain(websocket: WebSocket) -> None:
    with contextlib.suppress(WebSocketDisconnect, RuntimeError):
        while True:
            await websocket.receive_text()


@router.websocket("/api/events")
async def events(websocket: WebSocket) -> None:
    await websocket.app.state.hub.serve(websocket)
