"""HTTP client of the inference service's POST /grasp (multipart: rgb PNG, depth .npy, camera JSON).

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


def encode_request(rgb: np.ndarray, depth_m: np.ndarray, camera: PinholeCamera,
                   table_plane: TablePlane | None = None, with_extrinsic: bool = True) -> dict:
    """Multipart `files` for httpx: rgb as PNG, depth as float32 metres .npy, camera JSON."""
    ok, png = cv2.imencode(".png", cv2.cvtColor(np.ascontiguousarray(rgb), cv2.COLOR_RGB2BGR))
    if not ok:
        raise ValueError("cannot encode rgb as PNG")
    buf = io.BytesIO()
    np.save(buf, np.asarray(depth_m, dtype=np.float32))
    k = camera.intrinsics
    cam = {"fx": k.fx, "fy": k.fy, "cx": k.cx, "cy": k.cy, "depth_scale": k.depth_scale}
    if with_extrinsic:
        cam["T_world_camera"] = camera.T_world_camera.tolist()
    if table_plane is not None:
        cam["table_plane"] = list(table_plane.coefficients)
    return {
        "rgb": ("rgb.png", png.tobytes(), "image/png"),
        "depth": ("depth.npy", buf.getvalue(), "application/octet-stream"),
        "camera": ("camera.json", json.dumps(cam).encode(), "application/json"),
    }


API_KEY_ENV = "FSG_CLIENT_API_KEY"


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
              **params) -> dict:
        q = {"model": model, "top_k": top_k, "execute": str(execute).lower(), "overlay": str(overlay).lower()}
        q.update({k: v for k, v in params.items() if v is not None})
        files = encode_request(rgb, depth_m, camera, table_plane)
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
