"""HTTP client of the inference service's POST /grasp (multipart: rgb, depth, camera JSON).

Upload formats (`encode_request`): rgb `png` (default) or `npy` (uint8 (H, W, 3), no compression);
depth `npy` (float32 metres, default), `npy16` (uint16 in units of the camera's depth_scale m, the
RealSense z16 format) or `png` (16-bit PNG of the same units). The uncompressed .npy parts save the
service its PNG decodes at the price of bigger bodies (640 x 480: 0.9 MB rgb, 0.6 MB z16 depth).

Used by the demo of `make run`, the benchmarks and any Python cell software.
"""

from __future__ import annotations

import io
import json
import os
import time

import cv2
import httpx
import numpy as np

from .geometry import PinholeCamera, TablePlane
from .grasp_query import MAX_AVOID_POINTS

RGB_FORMATS = ("png", "npy")

DEPTH_FORMATS = ("npy", "npy16", "png")


def npy_bytes(a: np.ndarray) -> bytes:
    """`a` as the bytes of a .npy file (no pickle)."""
    buf = io.BytesIO()
    np.save(buf, a, allow_pickle=False)
    return buf.getvalue()


def depth_to_z16(depth_m: np.ndarray, depth_scale: float) -> np.ndarray:
    """(H, W) metres -> uint16 in units of depth_scale m, rounded; invalid (0, NaN, inf, negative)
    and beyond 65535 units -> 0."""
    units = np.asarray(depth_m, dtype=np.float64) / depth_scale
    with np.errstate(invalid="ignore"):
        ok = np.isfinite(units) & (units > 0) & (units < 65535.5)
    return np.where(ok, np.rint(units), 0).astype(np.uint16)


def _rgb_part(rgb: np.ndarray, fmt: str) -> tuple[str, bytes, str]:
    if fmt == "npy":
        a = np.asarray(rgb)
        if a.dtype != np.uint8 or a.ndim != 3 or a.shape[2] != 3:
            raise ValueError(f"rgb must be (H, W, 3) uint8, got {a.shape} {a.dtype}")
        return "rgb.npy", npy_bytes(a), "application/octet-stream"
    if fmt != "png":
        raise ValueError(f"rgb_format must be one of {RGB_FORMATS}, got {fmt!r}")
    ok, png = cv2.imencode(".png", cv2.cvtColor(np.ascontiguousarray(rgb), cv2.COLOR_RGB2BGR))
    if not ok:
        raise ValueError("cannot encode rgb as PNG")
    return "rgb.png", png.tobytes(), "image/png"


def _depth_part(depth_m: np.ndarray, depth_scale: float, fmt: str) -> tuple[str, bytes, str]:
    if fmt == "npy":
        return "depth.npy", npy_bytes(np.asarray(depth_m, dtype=np.float32)), "application/octet-stream"
    if fmt == "npy16":
        return "depth.npy", npy_bytes(depth_to_z16(depth_m, depth_scale)), "application/octet-stream"
    if fmt != "png":
        raise ValueError(f"depth_format must be one of {DEPTH_FORMATS}, got {fmt!r}")
    ok, png = cv2.imencode(".png", depth_to_z16(depth_m, depth_scale))
    if not ok:
        raise ValueError("cannot encode depth as PNG")
    return "depth.png", png.tobytes(), "image/png"


def encode_request(rgb: np.ndarray, depth_m: np.ndarray, camera: PinholeCamera,
                   table_plane: TablePlane | None = None, with_extrinsic: bool = True,
                   rgb_format: str = "png", depth_format: str = "npy") -> dict:
    """Multipart `files` for httpx: rgb (H, W, 3) uint8 RGB as `rgb_format` (png | npy), depth
    (H, W) metres as `depth_format` (npy: float32 m | npy16: uint16 x depth_scale m | png: 16-bit
    PNG x depth_scale m; npy16 and png round to the camera's depth_scale), camera JSON."""
    k = camera.intrinsics
    cam = {"fx": k.fx, "fy": k.fy, "cx": k.cx, "cy": k.cy, "depth_scale": k.depth_scale}
    if with_extrinsic:
        cam["T_world_camera"] = camera.T_world_camera.tolist()
    if table_plane is not None:
        cam["table_plane"] = list(table_plane.coefficients)
    return {
        "rgb": _rgb_part(rgb, rgb_format),
        "depth": _depth_part(depth_m, k.depth_scale, depth_format),
        "camera": ("camera.json", json.dumps(cam).encode(), "application/json"),
    }


API_KEY_ENV = "FSG_CLIENT_API_KEY"


class FailedGrasps:
    """A pick loop's memory of the grasps that failed since the last success: their pixels (the
    uploaded image's) go in the next request's `avoid`, so a camera that has not moved is not
    sent to the same failing spot again. A success clears it (the scene has changed); at most the
    last MAX_AVOID_POINTS are kept."""

    def __init__(self, enabled: bool = True):
        self.enabled = enabled
        self._points: list[tuple[float, float]] = []

    def failed(self, grasp: dict) -> None:
        """Remember an answered grasp (POST /grasp's grasps[i]) that failed."""
        if self.enabled:
            p = grasp["pixel"]
            self._points = (self._points + [(float(p["x"]), float(p["y"]))])[-MAX_AVOID_POINTS:]

    def succeeded(self) -> None:
        self._points.clear()

    def __len__(self) -> int:
        return len(self._points)

    def param(self) -> str | None:
        """The `avoid` query parameter ('u,v;u,v'), None when there is nothing to avoid."""
        return ";".join(f"{u:.1f},{v:.1f}" for u, v in self._points) or None


class GraspClient:
    """Synchronous client: `grasp(...)` returns the parsed JSON answer (raises on HTTP errors).
    api_key: sent as X-API-Key (default: $FSG_CLIENT_API_KEY when set). A 503 with Retry-After (queue
    full, models loading) is waited out and sent again, at most `retries` times and `max_wait_s`
    each, for requests without side effects (not with `execute`)."""

    def __init__(self, base_url: str, api_key: str | None = None, timeout: float = 30.0, retries: int = 3,
                 max_wait_s: float = 10.0):
        api_key = api_key if api_key is not None else os.environ.get(API_KEY_ENV)
        headers = {"X-API-Key": api_key} if api_key else {}
        self._http = httpx.Client(base_url=base_url, headers=headers, timeout=timeout)
        self.retries, self.max_wait_s = retries, max_wait_s

    def _retry_after(self, r: httpx.Response) -> float | None:
        """Seconds the server asked to wait (503 + Retry-After in seconds), else None."""
        if r.status_code != 503:
            return None
        try:
            return min(max(0.0, float(r.headers.get("retry-after", ""))), self.max_wait_s)
        except ValueError:
            return None

    def grasp(self, rgb, depth_m, camera: PinholeCamera, table_plane: TablePlane | None = None,
              model: str = "fsg", top_k: int = 5, execute: bool = False, overlay: bool = False,
              rgb_format: str = "png", depth_format: str = "npy", **params) -> dict:
        """POST /grasp of one frame (formats: `encode_request`); other `params` go in the query."""
        q = {"model": model, "top_k": top_k, "execute": str(execute).lower(), "overlay": str(overlay).lower()}
        q.update({k: v for k, v in params.items() if v is not None})
        files = encode_request(rgb, depth_m, camera, table_plane, rgb_format=rgb_format, depth_format=depth_format)
        try:
            r = self._http.post("/grasp", params=q, files=files)
        except httpx.RemoteProtocolError as exc:
            # A kept-alive connection closed by the server as the request went out (its idle
            # timeout racing a busy client). Without `execute` the request has no side effect, so
            # it is sent once more on a new connection; with `execute` a plan may have been
            # published, so the caller decides.
            if execute:
                raise RuntimeError(f"POST /grasp?execute=true: connection closed without an answer ({exc}); "
                                   "the plan may or may not have been published") from exc
            r = self._http.post("/grasp", params=q, files=files)
        for _ in range(0 if execute else self.retries):
            wait = self._retry_after(r)
            if wait is None:
                break
            time.sleep(wait)
            r = self._http.post("/grasp", params=q, files=files)
        if r.status_code >= 400:
            raise RuntimeError(f"POST /grasp -> {r.status_code}: {r.text[:300]}")
        return r.json()

    def get(self, path: str) -> httpx.Response:
        return self._http.get(path)

    def close(self) -> None:
        self._http.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
