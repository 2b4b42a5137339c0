"""Decoding and validation of the multipart parts of POST /grasp.

- `rgb`: PNG or JPEG, 8-bit, 3 channels (RGBA PNG: alpha dropped) -> (H, W, 3) uint8 RGB.
- `depth`: 16-bit single-channel PNG (units x camera.depth_scale metres) or `.npy` float32
  metres (H, W) -> (H, W) float32 metres, invalid = 0 (0, NaN, inf and negatives are invalid).
- `camera`: JSON per `fsg.schemas.CameraInfo`.

Image dimensions are read from the PNG / JPEG / NPY header before anything is decoded, so a
decompression bomb is refused (413, `max_pixels`) without allocating its pixels. A `.npy` is read
without unpickling (C or Fortran order; no structured or object dtypes); it decodes to the same
array, bit for bit, as the PNG of the same pixels.

A frame that arrived decoded (the Zenoh grasp queryable, fsg_inference.zenoh_grasp: fsg.frames)
passes arrays instead of bytes: rgb (H, W, 3) uint8, depth (H, W) float32 metres; they get the
same size checks and no decoding.
"""

from __future__ import annotations

import ast
import json
import math
import struct

import cv2
import numpy as np
from fsg.grasp_query import MAX_AVOID_POINTS
from fsg.schemas import CameraInfo
from pydantic import ValidationError

from .errors import ApiError, bad_input

PNG_SIG = b"\x89PNG\r\n\x1a\n"
NPY_MAGIC = b"\x93NUMPY"
# JPEG start-of-frame markers (baseline, progressive, lossless...; not DHT C4, JPG C8, DAC CC).
_SOF = {0xC0, 0xC1, 0xC2, 0xC3, 0xC5, 0xC6, 0xC7, 0xC9, 0xCA, 0xCB, 0xCD, 0xCE, 0xCF}

cv2.setNumThreads(1)  # per-request work is small; parallelism comes from the request pool


def sniff(data: bytes) -> str | None:
    """'png', 'jpeg', 'npy' or None, from the magic bytes."""
    if data.startswith(PNG_SIG):
        return "png"
    if data[:3] == b"\xff\xd8\xff":
        return "jpeg"
    if data.startswith(NPY_MAGIC):
        return "npy"
    return None


def png_header(data: bytes, field: str) -> tuple[int, int, int, int]:
    """(width, height, bit_depth, colour_type) from the IHDR chunk."""
    if len(data) < 33 or data[12:16] != b"IHDR":
        raise bad_input(f"{field}: truncated PNG (no IHDR header)", field, "undecodable_image")
    w, h, bit_depth, colour = struct.unpack(">IIBB", data[16:26])
    return w, h, bit_depth, colour


def jpeg_header(data: bytes, field: str) -> tuple[int, int, int, int]:
    """(width, height, bits per sample, components) from the first SOF segment."""
    i, n = 2, len(data)
    while i + 4 <= n:
        if data[i] != 0xFF:
            raise bad_input(f"{field}: corrupt JPEG (bad marker at byte {i})", field, "undecodable_image")
        marker = data[i + 1]
        if marker == 0xFF:  # fill byte
            i += 1
            continue
        if marker in (0x01,) or 0xD0 <= marker <= 0xD9:  # no length
            i += 2
            continue
        (length,) = struct.unpack(">H", data[i + 2:i + 4])
        if marker in _SOF:
            if i + 10 > n:
                break
            bits, h, w, comps = struct.unpack(">BHHB", data[i + 4:i + 10])
            return w, h, bits, comps
        if length < 2:
            break
        i += 2 + length
    raise bad_input(f"{field}: corrupt JPEG (no frame header)", field, "undecodable_image")


def header_size(data: bytes, field: str = "rgb") -> tuple[int, int] | None:
    """(width, height) of a PNG / JPEG / .npy from its header, None when it has none (decode reports why)."""
    if isinstance(data, np.ndarray):
        return int(data.shape[1]), int(data.shape[0])
    try:
        kind = sniff(data)
        if kind == "png":
            return png_header(data, field)[:2]
        if kind == "jpeg":
            return jpeg_header(data, field)[:2]
        if kind == "npy":
            shape = _npy_header(data, field)[0]
            return (shape[1], shape[0]) if len(shape) >= 2 else None
    except ApiError:
        return None
    return None


def _check_pixels(w: int, h: int, max_pixels: int, field: str) -> None:
    if w <= 0 or h <= 0:
        raise bad_input(f"{field}: image has zero size ({w}x{h})", field, "undecodable_image")
    if w * h > max_pixels:
        raise ApiError(413, "too_many_pixels",
                       f"{field}: {w}x{h} = {w * h} pixels exceeds the limit of {max_pixels}", field)


def _imdecode(data: bytes, field: str) -> np.ndarray:
    img = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_UNCHANGED)
    if img is None:
        raise bad_input(f"{field}: the image could not be decoded (corrupt or truncated)", field,
                        "undecodable_image")
    return img


def decode_rgb(data: bytes, max_pixels: int, field: str = "rgb") -> np.ndarray:
    """PNG / JPEG / .npy uint8 bytes (or an already decoded array) -> (H, W, 3) uint8 RGB."""
    if isinstance(data, np.ndarray):
        if data.dtype != np.uint8 or data.ndim != 3 or data.shape[2] != 3:
            raise bad_input(f"{field}: expected (H, W, 3) uint8, got {data.shape} {data.dtype}", field, "wrong_channels")
        _check_pixels(data.shape[1], data.shape[0], max_pixels, field)
        return data
    kind = sniff(data)
    if kind == "png":
        w, h, bits, colour = png_header(data, field)
        _check_pixels(w, h, max_pixels, field)
        if bits != 8:
            raise bad_input(f"{field}: PNG must be 8-bit per channel, got {bits}-bit", field, "wrong_dtype")
        if colour not in (2, 6):  # truecolour, truecolour + alpha
            raise bad_input(f"{field}: PNG must be RGB (3 channels), got colour type {colour}"
                            f"{' (grayscale)' if colour in (0, 4) else ' (palette)' if colour == 3 else ''}",
                            field, "wrong_channels")
    elif kind == "jpeg":
        w, h, bits, comps = jpeg_header(data, field)
        _check_pixels(w, h, max_pixels, field)
        if comps != 3:
            raise bad_input(f"{field}: JPEG must have 3 colour components, got {comps}", field, "wrong_channels")
    elif kind == "npy":
        return _npy_rgb(data, max_pixels, field)
    else:
        raise bad_input(f"{field}: not a PNG or JPEG image, nor a .npy uint8 (H, W, 3) array", field,
                        "undecodable_image")
    img = _imdecode(data, field)
    if img.dtype != np.uint8:
        raise bad_input(f"{field}: expected 8-bit image, got {img.dtype}", field, "wrong_dtype")
    if img.ndim != 3 or img.shape[2] not in (3, 4):
        raise bad_input(f"{field}: expected 3 channels, got shape {img.shape}", field, "wrong_channels")
    code = cv2.COLOR_BGR2RGB if img.shape[2] == 3 else cv2.COLOR_BGRA2RGB
    return cv2.cvtColor(img, code)


def _npy_header(data: bytes, field: str) -> tuple[tuple[int, ...], bool, np.dtype, int]:
    """(shape, fortran_order, dtype, data offset) of a .npy file, without unpickling anything."""
    if len(data) < 10:
        raise bad_input(f"{field}: truncated .npy header", field, "undecodable_image")
    major = data[6]
    if major == 1:
        (hlen,) = struct.unpack("<H", data[8:10])
        start = 10
    elif major in (2, 3):
        (hlen,) = struct.unpack("<I", data[8:12])
        start = 12
    else:
        raise bad_input(f"{field}: unsupported .npy version {major}", field, "undecodable_image")
    if hlen > 16384 or start + hlen > len(data):
        raise bad_input(f"{field}: truncated or oversized .npy header", field, "undecodable_image")
    try:
        header = ast.literal_eval(data[start:start + hlen].decode("latin1"))
        shape = tuple(int(s) for s in header["shape"])
        fortran = bool(header["fortran_order"])
        descr = header["descr"]
        if not isinstance(descr, str):
            raise ValueError("structured dtype")
        dtype = np.dtype(descr)
    except Exception as exc:  # noqa: BLE001 - any malformed header is the client's
        raise bad_input(f"{field}: malformed .npy header ({type(exc).__name__})", field,
                        "undecodable_image") from None
    return shape, fortran, dtype, start + hlen


def _npy_payload(data: bytes, field: str, shape: tuple[int, ...], fortran: bool, dtype: np.dtype,
                 offset: int) -> np.ndarray:
    """The array of a .npy as a view of `data` (no copy); 422 unless the payload is exactly its bytes."""
    count = math.prod(shape)
    n = count * dtype.itemsize
    if len(data) - offset != n:
        raise bad_input(f"{field}: .npy payload has {len(data) - offset} bytes, shape {shape} {dtype} needs {n}",
                        field, "undecodable_image")
    arr = np.frombuffer(data, dtype=dtype, count=count, offset=offset)
    return arr.reshape(shape, order="F" if fortran else "C")


def _npy_rgb(data: bytes, max_pixels: int, field: str) -> np.ndarray:
    """.npy uint8 (H, W, 3) RGB -> an owned (H, W, 3) uint8 RGB array in C order."""
    shape, fortran, dtype, offset = _npy_header(data, field)
    if dtype != np.uint8:
        raise bad_input(f"{field}: .npy colour image must be uint8 (H, W, 3) RGB, got dtype {dtype}", field,
                        "wrong_dtype")
    if len(shape) != 3 or shape[2] != 3:
        raise bad_input(f"{field}: .npy colour image must be (H, W, 3) RGB (3 channels), got shape {shape}",
                        field, "wrong_channels")
    _check_pixels(shape[1], shape[0], max_pixels, field)
    return np.array(_npy_payload(data, field, shape, fortran, dtype, offset), order="C")


Z16 = np.dtype("<u2")  # depth in units of camera.depth_scale metres (RealSense z16, 16-bit PNG)
F32 = np.dtype("<f4")  # depth in metres


def _z16_metres(z16: np.ndarray, depth_scale: float) -> np.ndarray:
    """uint16 depth (units of depth_scale m) -> an owned float32 metres array in C order; 0 stays 0."""
    depth = np.array(z16, dtype=np.float32, order="C")
    depth *= np.float32(depth_scale)
    return depth


def _f32_metres(arr: np.ndarray) -> np.ndarray:
    """float32 metres -> an owned C-order copy with 0 where not finite and positive."""
    depth = np.array(arr, dtype=np.float32, order="C")
    with np.errstate(invalid="ignore"):
        ok = np.isfinite(depth)
        ok &= depth > 0
    np.copyto(depth, np.float32(0), where=~ok)  # a masked copy, not a boolean-index scatter
    return depth


def _npy_depth(data: bytes, depth_scale: float, max_pixels: int, field: str) -> np.ndarray:
    """.npy uint16 (units of depth_scale m) or float32 metres, (H, W) or (H, W, 1) -> (H, W) float32 metres."""
    shape, fortran, dtype, offset = _npy_header(data, field)
    if dtype not in (F32, Z16):
        raise bad_input(f"{field}: .npy depth must be float32 metres or uint16 (units of camera.depth_scale m), "
                        f"got dtype {dtype}", field, "wrong_dtype")
    if len(shape) == 3 and shape[2] == 1:
        shape = shape[:2]
    if len(shape) != 2:
        raise bad_input(f"{field}: .npy depth must be 2-D (H, W), got shape {shape}", field, "wrong_channels")
    h, w = shape
    _check_pixels(w, h, max_pixels, field)
    arr = _npy_payload(data, field, shape, fortran, dtype, offset)
    return _z16_metres(arr, depth_scale) if dtype == Z16 else _f32_metres(arr)


def decode_depth(data: bytes, depth_scale: float, max_pixels: int, field: str = "depth") -> np.ndarray:
    """16-bit PNG, uint16 .npy (both units of depth_scale m) or float32 .npy metres (or an already
    decoded float32 metres array) -> (H, W) float32 metres, invalid pixels 0."""
    if isinstance(data, np.ndarray):
        if data.dtype != np.float32 or data.ndim != 2:
            raise bad_input(f"{field}: expected (H, W) float32 metres, got {data.shape} {data.dtype}", field,
                            "wrong_dtype")
        _check_pixels(data.shape[1], data.shape[0], max_pixels, field)
        depth = np.array(data, dtype=np.float32, order="C")  # own, writable copy
        with np.errstate(invalid="ignore"):
            depth[~(np.isfinite(depth) & (depth > 0))] = 0.0
        return depth
    kind = sniff(data)
    if kind == "png":
        w, h, bits, colour = png_header(data, field)
        _check_pixels(w, h, max_pixels, field)
        if bits != 16 or colour != 0:
            raise bad_input(f"{field}: depth PNG must be 16-bit single-channel (got {bits}-bit, colour "
                            f"type {colour}); or send a .npy, float32 metres or uint16", field, "wrong_dtype")
        img = _imdecode(data, field)
        if img.dtype != np.uint16 or img.ndim != 2:
            raise bad_input(f"{field}: depth PNG decoded to {img.dtype} {img.shape}, expected uint16 (H, W)",
                            field, "wrong_dtype")
        return _z16_metres(img, depth_scale)
    if kind == "npy":
        return _npy_depth(data, depth_scale, max_pixels, field)
    raise bad_input(f"{field}: not a 16-bit PNG or a .npy file", field, "undecodable_image")


def parse_camera(data: bytes, max_bytes: int, field: str = "camera") -> CameraInfo:
    """The camera JSON -> CameraInfo; errors name `camera.<key>`."""
    if len(data) > max_bytes:
        raise ApiError(413, "payload_too_large", f"{field}: JSON over {max_bytes} bytes", field)
    try:
        obj = json.loads(data)
    except (UnicodeDecodeError, ValueError) as exc:
        raise bad_input(f"{field}: not valid JSON ({exc})", field, "invalid_json") from None
    if not isinstance(obj, dict):
        raise bad_input(f"{field}: expected a JSON object with fx, fy, cx, cy, depth_scale", field, "invalid_camera")
    try:
        return CameraInfo.model_validate(obj)
    except ValidationError as exc:
        err = exc.errors()[0]
        loc = ".".join(str(p) for p in err.get("loc", ()) if not isinstance(p, int))
        name = f"{field}.{loc}" if loc else field
        msg = err.get("msg", "invalid value")
        raise bad_input(f"{name}: {msg}", name, "invalid_camera") from None
    except (ArithmeticError, TypeError) as exc:  # e.g. overflow of huge numbers inside a validator
        raise bad_input(f"{field}: numerically unusable values ({type(exc).__name__})", field,
                        "invalid_camera") from None


def check_same_size(rgb_size: tuple[int, int], depth: np.ndarray) -> None:
    """rgb_size: (width, height) of the colour image (from its header or its decoded array)."""
    (w, h), (dh, dw) = rgb_size, depth.shape[:2]
    if (w, h) != (dw, dh):
        raise bad_input(f"depth: size {dw}x{dh} differs from rgb {w}x{h} (depth must be aligned to colour)",
                        "depth", "size_mismatch")


def check_depth_valid(depth: np.ndarray) -> None:
    if not np.any(depth > 0):
        raise bad_input("depth: no valid pixel (all zero / NaN / non-positive)", "depth", "depth_invalid")


def parse_roi(text: str | None, width: int, height: int, size: int) -> tuple[int, int] | None:
    """'x0,y0' (top-left of the size x size crop, full-image pixels) -> (x0, y0); None = default."""
    if text is None or text.strip() == "" or text.strip().lower() in ("auto", "centre", "center"):
        return None
    parts = text.replace(" ", "").split(",")
    try:
        if len(parts) != 2:
            raise ValueError
        x0, y0 = (int(p) for p in parts)
    except ValueError:
        raise bad_input(f"roi: expected 'x0,y0' (integers), got {text[:40]!r}", "roi", "invalid_roi") from None
    if x0 < 0 or y0 < 0 or x0 + size > width or y0 + size > height:
        raise bad_input(f"roi: the {size}x{size} crop at x0={x0}, y0={y0} is outside the {width}x{height} image",
                        "roi", "roi_outside")
    return x0, y0



def parse_avoid(text: str | None, width: int, height: int) -> np.ndarray | None:
    """'u,v;u,v;...' (points to keep grasps away from, the uploaded image's pixels, e.g. the pixel
    of a grasp that just failed) -> (n, 2) float array; None or empty = none."""
    body = (text or "").replace(" ", "").strip(";")
    if body == "":
        return None
    pts = []
    for i, item in enumerate(body.split(";")):
        parts = item.split(",")
        try:
            if len(parts) != 2:
                raise ValueError
            u, v = (float(p) for p in parts)
            if not (np.isfinite(u) and np.isfinite(v)):
                raise ValueError
        except ValueError:
            raise bad_input(f"avoid: point {i} is {item[:40]!r}; expected 'u,v' (pixels), points separated by ';'",
                            "avoid", "invalid_avoid") from None
        if not (0 <= u <= width - 1 and 0 <= v <= height - 1):
            raise bad_input(f"avoid: point {i} ({u:g}, {v:g}) is outside the {width}x{height} image "
                            "(points are the uploaded image's pixels)", "avoid", "avoid_outside")
        pts.append((u, v))
    if len(pts) > MAX_AVOID_POINTS:
        raise bad_input(f"avoid: {len(pts)} points, at most {MAX_AVOID_POINTS}", "avoid", "too_many_avoid")
    return np.asarray(pts, np.float64)
