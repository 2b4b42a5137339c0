"""Zenoh publisher of GraspPlan messages on `fsg/<cell>/plans` (execute=true)."""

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
        self._lock = threading.Lock()
        self.error: str | None = None

    def open(self) -> None:
        import zenoh

        try:
            mode, connect, listen, scouting = self._conf  # empty endpoint lists: Zenoh's defaults
            self._session = zenoh.open(zenoh_config(mode, connect or None, listen or None, scouting,
                                                  self.config_file))
            self._pub = self._session.declare_publisher(self.key)
            self.error = None
            log.info("zenoh session open", extra={"key": self.key})
        except Exception as exc:  # noqa: BLE001 - reported by /readyz
            self.error = f"zenoh: {exc}"
            log.error("zenoh session failed: %s", exc)

    @property
    def connected(self) -> bool:
        return self._pub is not None

    def publish(self, plan: GraspPlan) -> None:
        if self._pub is None:
            raise RuntimeError(self.error or "zenoh session not open")
        with self._lock:
            self._pub.put(dumps(plan))

    def close(self) -> None:
        with self._lock:
            try:
                if self._pub is not None:
                    self._pub.undeclare()
                if self._session is not None:
                    self._session.close()
            except Exception as exc:  # noqa: BLE001
                log.warning("zenoh close: %s", exc)
            self._pub = self._session = None
