"""Structured JSON logs: one object per line with time, level, logger, message, request_id and extras."""

from __future__ import annotations

import contextvars
import json
import logging
import sys
import time

request_id_var: contextvars.ContextVar[str | None] = contextvars.ContextVar("fsg_request_id", default=None)
_STD = set(logging.LogRecord("", 0, "", 0, "", None, None).__dict__) | {"message", "asctime"}


class JsonFormatter(logging.Formatter):
    def format(self, record: logging.LogRecord) -> str:
        out = {"ts": round(time.time(), 3), "level": record.levelname, "logger": record.name,
               "msg": record.getMessage()}
        rid = request_id_var.get()
        if rid:
            out["request_id"] = rid
        for k, v in record.__dict__.items():
            if k not in _STD and not k.startswith("_"):
                out[k] = v
        if record.exc_info:
            out["exc"] = self.formatException(record.exc_info)
        return json.dumps(out, default=str)


def setup_logging(level: str = "INFO", json_logs: bool = True) -> None:
    """Route the fsg_inference / fsg loggers to stderr (JSON or plain text); idempotent."""
    for name in ("fsg_inference", "fsg"):
        lg = logging.getLogger(name)
        lg.setLevel(level.upper())
        if not any(getattr(h, "_fsg", False) for h in lg.handlers):
            h = logging.StreamHandler(sys.stderr)
            h._fsg = True  # type: ignore[attr-defined]
            h.setFormatter(JsonFormatter() if json_logs else
                           logging.Formatter("%(asctime)s %(levelname)s %(name)s: %(message)s"))
            lg.addHandler(h)
            lg.propagate = False
