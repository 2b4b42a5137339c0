"""What the operator's page (/ui, fsg_inference.routes.ui) sees of the cell over Zenoh: one
session, opened on the first use of the page's API, never for the service's other routes.

- one subscriber on `fsg/<cell>/status/*` whose StatusEvents fan out to every open event stream
  (server-sent events) and into a short backlog, so a page opened mid-job sees the job so far;
- the latest RGB-D frame, queried from the cell's camera queryable (`fsg/<cell>/camera/<id>/frame`,
  fsg.frames) when a viewer asks and the cached one is older than `frame_max_age_s`;
- the executors: liveliness tokens and their state queryables (fsg.schemas.ExecutorState);
- cancel / stop as ControlCommands on `fsg/<cell>/control`.

The session connects to the service's Zenoh endpoints (FSG_ZENOH_CONNECT, and FSG_ZENOH_LISTEN so
it also reaches a cell wired to the plan publisher's listening port), listens on none itself, and
reads the service's Zenoh config file (FSG_ZENOH_CONFIG: credentials, TLS) as the publisher does.
"""

from __future__ import annotations

import asyncio
import collections
import logging
import threading
import time

from fsg import keys
from fsg.frames import RGBDFrame, decode_frame
from fsg.schemas import ControlCommand, ExecutorState, StatusEvent, dumps, loads
from fsg.zenoh_config import zenoh_config

log = logging.getLogger("fsg_inference")


def _offer(q: asyncio.Queue, item: dict) -> None:
    """Put without blocking; a stream too slow to keep up loses its oldest event, not the loop."""
    if q.full():
        q.get_nowait()
    q.put_nowait(item)


class CellView:
    """The page's Zenoh side; thread-safe, lazily opened (`open()` is idempotent)."""

    def __init__(self, cell: str, mode: str = "peer", connect: list[str] | None = None,
                 listen: list[str] | None = None, multicast_scouting: bool = False, camera: str = "*",
                 frame_max_age_s: float = 1.0, backlog: int = 200, config_file=None):
        self.cell = cell
        self.camera = camera
        self.frame_max_age_s = frame_max_age_s
        endpoints = list(dict.fromkeys([*(connect or []), *(listen or [])]))
        self._conf = (mode, endpoints, multicast_scouting, config_file)
        self._lock = threading.Lock()
        self._frame_lock = threading.Lock()
        self._session = None
        self._sub = None
        self.error: str | None = None
        self.backlog: collections.deque[dict] = collections.deque(maxlen=backlog)
        self._listeners: set[tuple[asyncio.AbstractEventLoop, asyncio.Queue]] = set()
        self.frame: RGBDFrame | None = None
        self.frame_at = 0.0  # time.monotonic() of the frame's arrival
        self.frame_seq = 0
        self._next_id = 0  # event ids of this service instance: the SSE `id`, for a stream's resumption
        self.last_answer: dict | None = None
        self.last_answer_frame_seq: int | None = None
        self.planned: tuple[RGBDFrame, int] | None = None  # the frame of the last plan (execute ranks it again)

    # ------------------------------------------------------------------ session
    def open(self):
        """The Zenoh session (opened on first call); RuntimeError when it cannot open."""
        with self._lock:
            if self._session is not None:
                return self._session
            import zenoh

            mode, endpoints, scouting, config_file = self._conf
            try:  # the service's Zenoh config file (credentials, TLS) under the explicit settings
                self._session = zenoh.open(zenoh_config(mode, endpoints, [] if mode == "peer" else None, scouting,
                                                        config_file))
                self._sub = self._session.declare_subscriber(keys.status_all(self.cell), self._on_status)
                self.error = None
            except Exception as exc:  # noqa: BLE001 - shown on the page
                self.error = f"zenoh: {exc}"
                self._session = None
                raise RuntimeError(self.error) from None
            log.info("ui: zenoh session open", extra={"key": keys.status_all(self.cell)})
            return self._session

    def close(self) -> None:
        with self._lock:
            try:
                if self._sub is not None:
                    self._sub.undeclare()
                if self._session is not None:
                    self._session.close()
            except Exception as exc:  # noqa: BLE001
                log.warning("ui: zenoh close: %s", exc)
            self._sub = self._session = None

    # ------------------------------------------------------------------ status events
    def _on_status(self, sample) -> None:
        try:
            ev = loads(StatusEvent, sample.payload.to_bytes())
        except Exception:  # noqa: BLE001 - foreign payloads are ignored
            return
        with self._lock:
            self._next_id += 1
            item = {**ev.model_dump(mode="json"), "final": ev.final, "event_id": self._next_id}
            self.backlog.append(item)
            listeners = list(self._listeners)
        for loop, q in listeners:
            try:
                loop.call_soon_threadsafe(_offer, q, item)
            except RuntimeError:  # the stream's loop is gone
                pass

    def listen(self, loop: asyncio.AbstractEventLoop) -> asyncio.Queue:
        """A queue of the status events (dicts) from now on, filled on `loop` (opens the session)."""
        self.open()
        q: asyncio.Queue = asyncio.Queue(maxsize=1000)
        with self._lock:
            self._listeners.add((loop, q))
        return q

    def unlisten(self, q: asyncio.Queue) -> None:
        with self._lock:
            self._listeners = {(lp, x) for lp, x in self._listeners if x is not q}

    def recent_events(self, after: int = 0) -> list[dict]:
        """The backlog's events with an event_id above `after`, oldest first."""
        with self._lock:
            return [e for e in self.backlog if e["event_id"] > after]

    # ------------------------------------------------------------------ frames
    def latest_frame(self, fresh: bool = False, timeout: float = 10.0) -> tuple[RGBDFrame, int]:
        """The cached frame and its seq, or a new one from the camera when asked for or older than
        frame_max_age_s."""
        with self._frame_lock:
            now = time.monotonic()
            if fresh or self.frame is None or now - self.frame_at > self.frame_max_age_s:
                self.frame = self._query_frame(timeout)
                self.frame_at = time.monotonic()
                self.frame_seq += 1
            return self.frame, self.frame_seq

    def cached_frame(self) -> tuple[RGBDFrame | None, int]:
        with self._frame_lock:
            return self.frame, self.frame_seq

    def _query_frame(self, timeout: float) -> RGBDFrame:
        session = self.open()
        key = keys.camera_frame_all(self.cell) if self.camera == "*" else keys.camera_frame(self.cell, self.camera)
        for r in session.get(key, timeout=timeout):
            if r.ok is not None:
                return decode_frame(r.ok.payload.to_bytes())
            raise RuntimeError(f"camera: {r.err.payload.to_bytes().decode(errors='replace')}")
        raise TimeoutError(f"no camera of cell {self.cell} answered on {key} within {timeout:.0f} s")

    # ------------------------------------------------------------------ executors
    def executors(self, timeout: float = 1.0) -> dict:
        """{"alive": [ids with a liveliness token], "states": [ExecutorState dicts]}."""
        session = self.open()
        alive = []
        for r in session.liveliness().get(keys.executor_liveliness_all(self.cell), timeout=timeout):
            if r.ok is not None:
                try:
                    alive.append(keys.executor_id_from_liveliness_key(str(r.ok.key_expr)))
                except ValueError:
                    pass
        states = []
        for r in session.get(keys.executor_state_all(self.cell), timeout=timeout):
            if r.ok is not None:
                try:
                    states.append(loads(ExecutorState, r.ok.payload.to_bytes()).model_dump(mode="json"))
                except Exception:  # noqa: BLE001 - foreign payloads are ignored
                    pass
        return {"alive": sorted(alive), "states": sorted(states, key=lambda s: s["executor_id"])}

    def control(self, cmd: ControlCommand) -> None:
        import zenoh

        self.open().put(keys.control(self.cell), dumps(cmd), congestion_control=zenoh.CongestionControl.BLOCK)
