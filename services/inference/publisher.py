"""Zenoh publisher of GraspPlan messages on `fsg/<cell>/plans` (execute=true), and what the
service knows of the cell through it: whether a router / peer is reachable (a client's or a
connecting peer's session reconnects by itself when the router comes back; `connected` follows),
and which executors are alive (their liveliness tokens, `fsg/<cell>/executor/*`), so that
execute=true answers 503 instead of a job id nobody receives. A session that cannot open at
start-up (no router yet) is retried in the background every `retry_s` seconds. Other parts of the
service declare their entities on the same session (`on_open`: the grasp queryable,
fsg_inference.zenoh_grasp), so the service is one Zenoh participant with one set of endpoints."""

from __future__ import annotations

import logging
import threading

from fsg import keys
from fsg.schemas import GraspPlan, dumps
from fsg.zenoh_config import zenoh_config

log = logging.getLogger(__name__)


class PlanPublisher:
    """Owns one Zenoh session and a publisher on the cell's plans key; thread-safe `publish`."""

    def __init__(self, cell: str, mode: str = "peer", connect: list[str] | None = None,
                 listen: list[str] | None = None, multicast_scouting: bool = False, config_file=None):
        self.cell = cell
        self.key = keys.plans(cell)
        self._conf = (mode, connect or [], listen or [], multicast_scouting)
        self.config_file = config_file  # a Zenoh JSON5 file (credentials, TLS), the settings over it
        self._session = None
        self._pub = None
        self._live_sub = None
        self._alive: set[str] = set()
        self._lock = threading.Lock()
        self._closed = threading.Event()
        self._retry: threading.Thread | None = None
        self.retry_s = 2.0
        self.error: str | None = None
        self._on_open: list = []  # callables(session), run once the session is open

    def open(self) -> None:
        """Open the session; on failure keep retrying in a background thread until `close()`."""
        if not self._try_open() and self._retry is None:
            self._retry = threading.Thread(target=self._retry_loop, name="fsg-zenoh-retry", daemon=True)
            self._retry.start()

    def _retry_loop(self) -> None:
        while not self._closed.wait(self.retry_s):
            if self._try_open():
                return

    def _try_open(self) -> bool:
        import zenoh

        try:
            mode, connect, listen, scouting = self._conf  # empty endpoint lists: Zenoh's defaults
            self._session = zenoh.open(zenoh_config(mode, connect or None, listen or None, scouting,
                                                    self.config_file))
            self._pub = self._session.declare_publisher(self.key)
            self._live_sub = self._session.liveliness().declare_subscriber(
                keys.executor_liveliness_all(self.cell), self._on_liveliness, history=True)
            self.error = None
            for fn in list(self._on_open):
                fn(self._session)
            log.info("zenoh session open", extra={"key": self.key})
            if self._closed.is_set():  # closed while opening
                self.close()
            return True
        except Exception as exc:  # noqa: BLE001 - reported by /readyz
            self.error = f"zenoh: {exc}"
            log.error("zenoh session failed (retrying every %.0f s): %s", self.retry_s, exc)
            return False

    def _on_liveliness(self, sample) -> None:
        import zenoh

        try:
            eid = keys.executor_id_from_liveliness_key(str(sample.key_expr))
        except ValueError:
            return
        with self._lock:
            if sample.kind == zenoh.SampleKind.PUT:
                self._alive.add(eid)
            else:
                self._alive.discard(eid)

    def on_open(self, fn) -> None:
        """Run `fn(session)` once the session is open (now, if it already is)."""
        self._on_open.append(fn)
        if self._session is not None and self._pub is not None:
            fn(self._session)

    @property
    def needs_remote(self) -> bool:
        """A client, or a peer told where to connect: it is connected only while one is reachable.
        A peer that only listens is the meeting point itself (connected once open)."""
        mode, connect, _, _ = self._conf
        return mode == "client" or bool(connect)

    @property
    def reachable(self) -> bool:
        """A router or peer is connected to the session now."""
        s = self._session
        if s is None:
            return False
        try:
            info = s.info
            return bool(list(info.routers_zid()) or list(info.peers_zid()))
        except Exception:  # noqa: BLE001 - a closing session
            return False

    @property
    def connected(self) -> bool:
        if self._pub is None:
            return False
        return self.reachable if self.needs_remote else True

    @property
    def executors_alive(self) -> list[str]:
        with self._lock:
            return sorted(self._alive)

    def publish(self, plan: GraspPlan) -> None:
        if self._pub is None:
            raise RuntimeError(self.error or "zenoh session not open")
        with self._lock:
            self._pub.put(dumps(plan))

    def close(self) -> None:
        self._closed.set()
        with self._lock:
            try:
                if self._live_sub is not None:
                    self._live_sub.undeclare()
                if self._pub is not None:
                    self._pub.undeclare()
                if self._session is not None:
                    self._session.close()
            except Exception as exc:  # noqa: BLE001
                log.warning("zenoh close: %s", exc)
            self._pub = self._session = self._live_sub = None
