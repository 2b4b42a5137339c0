"""The loop of the executor's threads that take work from a queue (the intake, the simulation's
services): each (kind, item) goes to a handler until ("quit", _); a failing item is logged and the
thread goes on, since it must survive any message."""

from __future__ import annotations

import logging
import queue
from collections.abc import Callable

log = logging.getLogger("fsg.executor")


def serve_inbox(inbox: queue.Queue, handle: Callable[[str, object], None], what: str = "message") -> None:
    while True:
        kind, item = inbox.get()
        if kind == "quit":
            return
        try:
            handle(kind, item)
        except Exception:  # noqa: BLE001 - the thread must survive any message
            log.exception("error handling a %s %s", kind, what)
