"""`CameraNode`: one frame source served on Zenoh (`fsg camera run`).

Zenoh entities (cell `C`, camera id `ID`):

- queryable `fsg/C/camera/ID/frame` (`fsg.keys.camera_frame`, the key the simulated executor serves):
  answers the latest frame in the binary layout of `fsg.frames` (256-byte header, RGB, uint16 depth
  times depth_scale); a reply error `camera ID: ...` when no fresh frame is at hand (not streaming
  yet, device lost, or the last frame older than `max_age_s`);
- optional periodic puts of the same payload on the same key (`publish_hz` > 0, at most the
  source's own rate);
- liveliness token `fsg/C/camera/ID` (`fsg.keys.camera_liveliness`), declared when frames flow and
  withdrawn when the device is lost or the node stops.

The capture thread opens the source, reads frames and re-opens it after a `DeviceLost` / timeout,
every `reconnect_s` seconds (doubling up to `reconnect_max_s`), with one log line per state change:
`camera ID: streaming ...`, `camera ID: device lost (...)`, `camera ID: reconnect attempt N failed
(...)`, `camera ID: device back after X s`. A `CameraInputError` (bad recording, bad configuration)
is fatal: the node stops and `error` holds the message.

The frame's `T_world_camera` (camera-to-world 4x4, metres) is the calibration's when one is given
(`fsg calibrate` file), else the source's own (a replay's camera.json), else absent.
"""

from __future__ import annotations

import logging
import threading
import time

import numpy as np

from .. import keys
from ..frames import encode_frame
from .source import CameraError, CameraInputError, DeviceLost, FrameSource

log = logging.getLogger("fsg.camera")


def zenoh_config(mode: str = "peer", listen: list[str] | None = None, connect: list[str] | None = None,
                 multicast_scouting: bool = False):
    """The node's zenoh.Config with the executor's options (`--mode`, `--listen`, `--connect`;
    endpoints like tcp/127.0.0.1:7447), built by `fsg.zenoh_config`: the endpoints exactly as given
    (a peer without --listen listens nowhere), multicast scouting off unless asked."""
    from ..zenoh_config import zenoh_config as build

    if mode not in ("peer", "client"):
        raise CameraInputError(f"zenoh mode must be peer or client, got {mode!r}")
    return build(mode, connect=list(connect or []), listen=list(listen or []) if mode == "peer" else None,
                 multicast_scouting=multicast_scouting)


class CameraNode:
    """Serve `source` as camera `camera_id` of `cell` (module docstring).

    zenoh_conf: a zenoh.Config (see `zenoh_config`); publish_hz: periodic puts per second (0: off);
    T_world_camera: 4x4 camera-to-world (metres) that replaces the source's; calib_intrinsics:
    (fx, fy, cx, cy, width, height) the calibration was made with, checked against the first frame
    (a warning when they differ); read_timeout_s: longest wait for one frame before the device
    counts as lost (default max(1 s, 5 periods)); max_age_s: oldest frame a query gets (default
    the same).
    """

    def __init__(self, source: FrameSource, cell: str, camera_id: str, zenoh_conf=None, publish_hz: float = 0.0,
                 T_world_camera=None, calib_intrinsics=None, read_timeout_s: float | None = None,
                 max_age_s: float | None = None, reconnect_s: float = 0.5, reconnect_max_s: float = 5.0):
        self.source = source
        self.cell = cell
        self.camera_id = camera_id
        self.key = keys.camera_frame(cell, camera_id)  # validates cell and id
        if len(camera_id.encode("ascii", "replace")) > 8:
            raise CameraInputError(f"camera id {camera_id!r}: at most 8 ASCII characters (the frame header's field)")
        if publish_hz < 0:
            raise CameraInputError(f"publish_hz must be >= 0, got {publish_hz}")
        self.token_key = keys.camera_liveliness(cell, camera_id)
        self.zenoh_conf = zenoh_conf
        self.publish_hz = float(publish_hz)
        self.T_world_camera = None if T_world_camera is None else np.asarray(T_world_camera, np.float64)
        self.calib_intrinsics = calib_intrinsics
        period = max(float(getattr(source, "period_s", 0.1) or 0.1), 1e-3)
        self.read_timeout_s = read_timeout_s or max(1.0, 5 * period)
        self.max_age_s = max_age_s or max(1.0, 5 * period)
        self.reconnect_s = reconnect_s
        self.reconnect_max_s = reconnect_max_s
        self.frames = 0  # frames read since start
        self.reconnects = 0  # times the device came back after a loss
        self.queries = 0
        self.puts = 0
        self.error: str | None = None  # fatal error (the node stopped)
        self.input_error = False  # ... caused by bad input (a recording, the configuration)
        self._lock = threading.Lock()
        self._latest: tuple[bytes, float] | None = None
        self._streaming = threading.Event()
        self._stop = threading.Event()
        self._session = None
        self._queryable = None
        self._token = None
        self._thread: threading.Thread | None = None
        self._checked_intrinsics = False

    # ------------------------------------------------------------------ life cycle
    def start(self) -> CameraNode:
        import zenoh

        self._session = zenoh.open(self.zenoh_conf if self.zenoh_conf is not None else zenoh_config())
        self._queryable = self._session.declare_queryable(self.key, self._on_query)
        self._thread = threading.Thread(target=self._loop, name=f"camera-{self.camera_id}", daemon=True)
        self._thread.start()
        log.info("camera %s: serving %s (queryable%s)", self.camera_id, self.key,
                 f", puts at {self.publish_hz:g} Hz" if self.publish_hz else "")
        return self

    def stop(self, timeout: float = 10.0) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout)
        self._withdraw()
        for ent in (self._queryable,):
            if ent is not None:
                try:
                    ent.undeclare()
                except Exception:  # noqa: BLE001 - session may be closing
                    pass
        self._queryable = None
        if self._session is not None:
            self._session.close()
            self._session = None
        try:
            self.source.close()
        except Exception:  # noqa: BLE001
            log.exception("camera %s: closing the source failed", self.camera_id)

    def __enter__(self) -> CameraNode:
        return self.start()

    def __exit__(self, *exc) -> None:
        self.stop()

    @property
    def streaming(self) -> bool:
        return self._streaming.is_set()

    @property
    def running(self) -> bool:
        return self._thread is not None and self._thread.is_alive()

    def wait_streaming(self, timeout: float) -> bool:
        return self._streaming.wait(timeout)

    def latest(self) -> bytes | None:
        with self._lock:
            return self._latest[0] if self._latest else None

    # ------------------------------------------------------------------ Zenoh side
    def _on_query(self, query) -> None:
        self.queries += 1
        with self._lock:
            latest = self._latest
        if latest is None or not self._streaming.is_set():
            why = self.error or ("device lost, reconnecting" if self.frames else "not streaming yet")
            query.reply_err(f"camera {self.camera_id}: no frame ({why})".encode())
            return
        age = time.monotonic() - latest[1]
        if age > self.max_age_s:
            query.reply_err(f"camera {self.camera_id}: no fresh frame (latest {age:.1f} s old)".encode())
            return
        query.reply(self.key, latest[0])

    def _declare(self) -> None:
        if self._token is None and self._session is not None:
            self._token = self._session.liveliness().declare_token(self.token_key)
        self._streaming.set()

    def _withdraw(self) -> None:
        self._streaming.clear()
        tok, self._token = self._token, None
        if tok is not None:
            try:
                tok.undeclare()
            except Exception:  # noqa: BLE001
                pass

    # ------------------------------------------------------------------ capture loop
    def _loop(self) -> None:
        try:
            self._run()
        except CameraInputError as exc:
            self.error, self.input_error = str(exc), True
            log.error("camera %s: stopped: %s", self.camera_id, exc)
        except Exception as exc:  # noqa: BLE001 - never die silently
            self.error = f"{type(exc).__name__}: {exc}"
            log.exception("camera %s: stopped on an unexpected error", self.camera_id)
        finally:
            self._withdraw()

    def _open(self) -> bool:
        """Open the source, retrying CameraError with a backoff; False when stopped meanwhile."""
        attempt, delay = 0, self.reconnect_s
        while not self._stop.is_set():
            attempt += 1
            try:
                self.source.open()
                return True
            except CameraError as exc:
                log.warning("camera %s: %s attempt %d failed (%s); retrying in %.1f s", self.camera_id,
                            "reconnect" if self.frames else "open", attempt, exc, delay)
                try:
                    self.source.close()
                except Exception:  # noqa: BLE001
                    pass
                if self._stop.wait(delay):
                    return False
                delay = min(delay * 2, self.reconnect_max_s)
        return False

    def _run(self) -> None:
        next_put = 0.0
        lost_at: float | None = None
        while not self._stop.is_set():
            if not self._open():
                return
            log.info("camera %s: streaming: %s", self.camera_id, self.source.describe())
            while not self._stop.is_set():
                try:
                    frame = self.source.read(self.read_timeout_s)
                except EOFError as exc:
                    log.info("camera %s: %s; stopping", self.camera_id, exc)
                    self._stop.set()
                    return
                except (DeviceLost, CameraError, TimeoutError) as exc:
                    lost_at = time.monotonic()
                    self._withdraw()
                    log.warning("camera %s: device lost (%s); liveliness token withdrawn, reconnecting",
                                self.camera_id, exc)
                    try:
                        self.source.close()
                    except Exception:  # noqa: BLE001
                        pass
                    break
                payload = self._encode(frame)
                now = time.monotonic()
                with self._lock:
                    self._latest = (payload, now)
                self.frames += 1
                if not self._streaming.is_set():
                    if lost_at is not None:
                        self.reconnects += 1
                        log.info("camera %s: device back after %.1f s; streaming again", self.camera_id,
                                 now - lost_at)
                        lost_at = None
                    self._declare()
                if self.publish_hz and now >= next_put and self._session is not None:
                    self._session.put(self.key, payload)
                    self.puts += 1
                    next_put = max(next_put + 1.0 / self.publish_hz, now)

    def _encode(self, frame) -> bytes:
        frame.camera_id = self.camera_id
        if self.T_world_camera is not None:
            frame.T_world_camera = self.T_world_camera
        if not self._checked_intrinsics and self.calib_intrinsics is not None:
            self._checked_intrinsics = True
            k = frame.intrinsics
            fx, fy, cx, cy, w, h = self.calib_intrinsics
            if (w, h) != (k.width, k.height) or max(abs(fx - k.fx) / k.fx, abs(fy - k.fy) / k.fy) > 0.01 \
                    or max(abs(cx - k.cx), abs(cy - k.cy)) > 0.01 * k.width:
                log.warning("camera %s: the calibration was made with intrinsics fx %.1f fy %.1f cx %.1f cy %.1f "
                            "at %dx%d, the stream has fx %.1f fy %.1f cx %.1f cy %.1f at %dx%d: recalibrate",
                            self.camera_id, fx, fy, cx, cy, w, h, k.fx, k.fy, k.cx, k.cy, k.width, k.height)
        return encode_frame(frame)
