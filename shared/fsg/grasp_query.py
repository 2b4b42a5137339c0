"""Grasps over Zenoh: the query of the service's queryable `fsg/<cell>/grasp` (fsg.keys.grasp) and
its client, for cell software that lives on Zenoh and never speaks HTTP.

A query's payload is either

- JSON options `{"camera_id": "cam0", "top_k": 3, "model": "fsg", "execute": false}`: the service
  takes the latest frame of that camera (`fsg/<cell>/camera/<camera_id>/frame`); or
- one RGB-D frame in the binary layout of fsg.frames, with the same options (camera_id left out)
  as JSON in the query's attachment (none: the defaults).

Options (`GraspOptions`, the query parameters of POST /grasp): top_k (1..50, default 5), model
(default: the service's default model), execute (publish the top grasp as a plan), roi ("x0,y0"),
overlay, stream (temporal-filter stream id), avoid ("u,v;u,v": pixels no grasp may lie near) and
avoid_radius_m (default 0.03). An unknown option is an error naming it.

The reply is the JSON of POST /grasp (fsg.schemas.GraspResponse), encoding application/json, with
the answering replica's id in the reply's attachment (`{"replica": id}`); an error is a reply error
whose payload is the HTTP error body `{"error": {"code", "message", "field"}}`.

Replicas: every service process declares `fsg/<cell>/grasp` as a *complete* queryable, and the
client queries it with target BEST_MATCHING, so Zenoh routes each query to exactly one replica
(the nearest complete one; never to all, so execute=true publishes one plan), and with
consolidation NONE, so the one reply is handed over as it arrives. Zenoh picks the same replica
for every query while it lives (it fails over to another when that one's queryable goes), so to
share load the client can spread its queries (`spread=True`) round robin over the replicas alive
(liveliness tokens `fsg/<cell>/inference/<id>`), each on its own key
`fsg/<cell>/inference/<id>/grasp`. A replica that dies mid-query closes its session: the query
ends without a reply (`GraspNoReply`) at once, or at the latest after `timeout` seconds.
"""

from __future__ import annotations

import itertools
import json
import threading
import time
from typing import Annotated

from pydantic import BaseModel, ConfigDict, Field, ValidationError

from . import keys

Id = Annotated[str, Field(min_length=1, max_length=128, pattern=r"^[A-Za-z0-9_.\-]+$")]
#: At most this many avoided points per request (the `avoid` option; parsed by fsg_inference.decode).
MAX_AVOID_POINTS = 32
FRAME_MAGIC = b"FSGF"  # fsg.frames.MAGIC: a payload starting with it is a frame


class GraspOptions(BaseModel):
    """The options of one grasp query (the query parameters of POST /grasp, plus camera_id)."""

    model_config = ConfigDict(extra="forbid")

    camera_id: Id | None = None
    top_k: int = Field(5, ge=1, le=50)
    model: str | None = Field(None, max_length=64)
    execute: bool = False
    roi: str | None = Field(None, max_length=40)
    overlay: bool = False
    stream: Id | None = None
    avoid: str | None = Field(None, max_length=1000)
    avoid_radius_m: float = Field(0.03, gt=0, le=0.25)


class OptionsError(ValueError):
    """Options that do not validate; `field` names the option at fault."""

    def __init__(self, message: str, field: str | None):
        super().__init__(message)
        self.field = field


def parse_options(data: bytes | None, what: str = "payload") -> GraspOptions:
    """GraspOptions of a JSON object (bytes; None or empty: the defaults); OptionsError naming the field."""
    if not data:
        return GraspOptions()
    try:
        obj = json.loads(data)
    except (UnicodeDecodeError, ValueError) as exc:
        raise OptionsError(f"{what}: not valid JSON ({exc})", what) from None
    if not isinstance(obj, dict):
        raise OptionsError(f"{what}: expected a JSON object of options (camera_id, top_k, model, execute, ...)",
                           what)
    try:
        return GraspOptions.model_validate(obj)
    except ValidationError as exc:
        err = exc.errors()[0]
        field = ".".join(str(p) for p in err.get("loc", ())) or what
        msg = "unknown option" if err.get("type") == "extra_forbidden" else err.get("msg", "invalid value")
        raise OptionsError(f"{field}: {msg}", field) from None


def is_frame(payload: bytes) -> bool:
    return bytes(payload[:4]) == FRAME_MAGIC


class GraspQueryError(RuntimeError):
    """The service's error reply (its HTTP error body: code, message, field), or no reply at all."""

    def __init__(self, code: str, message: str, field: str | None = None, replica: str | None = None):
        super().__init__(f"{code}: {message}")
        self.code, self.message, self.field, self.replica = code, message, field, replica

    @classmethod
    def from_payload(cls, payload: bytes) -> GraspQueryError:
        try:
            e = json.loads(payload)["error"]
            return cls(str(e["code"]), str(e["message"]), e.get("field"))
        except (ValueError, KeyError, TypeError):
            return cls("error", bytes(payload).decode(errors="replace")[:300])


class GraspNoReply(GraspQueryError, TimeoutError):
    """No replica answered: none is declared, or the one that had the query went away (died) or
    did not answer within the timeout."""


class ZenohGraspClient:
    """`grasp()` over Zenoh on an open session (a zenoh.Session the caller owns).

    spread: send each query to the next replica alive in turn (their own keys) instead of the
    cell's shared key, where Zenoh would pick the same one every time; with none seen alive yet,
    the shared key."""

    def __init__(self, session, cell: str = keys.DEFAULT_CELL, spread: bool = False):
        self.session, self.cell, self.spread = session, cell, spread
        self.key = keys.grasp(cell)
        self._alive: dict[str, None] = {}
        self._lock = threading.Lock()
        self._turn = itertools.count()
        self._live_sub = None
        if spread:
            self._live_sub = session.liveliness().declare_subscriber(
                keys.inference_liveliness_all(cell), self._on_liveliness, history=True)

    def _on_liveliness(self, sample) -> None:
        import zenoh

        try:
            rid = keys.replica_id_from_liveliness_key(str(sample.key_expr))
        except ValueError:
            return
        with self._lock:
            if sample.kind == zenoh.SampleKind.PUT:
                self._alive[rid] = None
            else:
                self._alive.pop(rid, None)

    @property
    def replicas(self) -> list[str]:
        """The replicas seen alive (spread=True only)."""
        with self._lock:
            return sorted(self._alive)

    def _target_key(self) -> str:
        with self._lock:
            alive = sorted(self._alive)
        if not alive:
            return self.key
        return keys.inference_grasp(self.cell, alive[next(self._turn) % len(alive)])

    def grasp(self, camera_id: str | None = None, frame=None, **options) -> dict:
        """The service's answer (POST /grasp's JSON, a dict) for the latest frame of `camera_id`, or
        for `frame` (an fsg.frames.RGBDFrame or its encoded bytes); options as `grasp_reply`."""
        return self.grasp_reply(camera_id, frame, **options)[0]

    def grasp_reply(self, camera_id: str | None = None, frame=None, *, top_k: int = 5, model: str | None = None,
                    execute: bool = False, roi: str | None = None, overlay: bool = False,
                    stream: str | None = None, timeout: float = 30.0,
                    replica: str | None = None, avoid: str | None = None,
                    avoid_radius_m: float | None = None) -> tuple[dict, str | None]:
        """(answer, id of the replica that answered). `replica`: ask that replica only; timeout:
        seconds. GraspQueryError for the service's error reply, GraspNoReply when no reply came."""
        import zenoh

        if (camera_id is None) == (frame is None):
            raise ValueError("give camera_id or frame (one of them)")
        opts = {"top_k": top_k, "execute": execute}
        opts.update({k: v for k, v in (("model", model), ("roi", roi), ("stream", stream), ("avoid", avoid),
                                       ("avoid_radius_m", avoid_radius_m)) if v is not None})
        if overlay:
            opts["overlay"] = True
        attachment = None
        if frame is None:
            payload = json.dumps({"camera_id": camera_id, **opts}).encode()
        else:
            from .frames import encode_frame

            payload = frame if isinstance(frame, (bytes, bytearray, memoryview)) else encode_frame(frame)
            attachment = json.dumps(opts).encode()
        key = keys.inference_grasp(self.cell, replica) if replica else (
            self._target_key() if self.spread else self.key)
        t0 = time.monotonic()
        replies = self.session.get(key, payload=bytes(payload), attachment=attachment, timeout=timeout,
                                   target=zenoh.QueryTarget.BEST_MATCHING,
                                   consolidation=zenoh.ConsolidationMode.NONE,
                                   encoding="application/json" if frame is None else "application/octet-stream")
        for r in replies:
            rid = None
            if r.ok is not None:
                att = r.ok.attachment
                if att is not None:
                    try:
                        rid = json.loads(att.to_bytes()).get("replica")
                    except (ValueError, AttributeError):
                        rid = None
                return json.loads(r.ok.payload.to_bytes()), rid
            body = r.err.payload.to_bytes()
            if str(r.err.encoding).startswith("application/json"):  # the service's error body
                raise GraspQueryError.from_payload(body)
            # Zenoh's own error: the query timed out ("Timeout") with no reply
            raise GraspNoReply("timeout", f"{key}: no reply within {timeout:g} s "
                                          f"({body.decode(errors='replace')[:100]})")
        waited = time.monotonic() - t0
        if waited >= timeout * 0.98:
            raise GraspNoReply("timeout", f"{key}: no reply within {timeout:g} s")
        raise GraspNoReply("no_reply", f"{key}: the query ended after {waited:.2f} s without a reply (no replica "
                                       "serves it, or the one that had it went away)")

    def close(self) -> None:
        if self._live_sub is not None:
            try:
                self._live_sub.undeclare()
            except Exception:  # noqa: BLE001 - a closing session
                pass
            self._live_sub = None
