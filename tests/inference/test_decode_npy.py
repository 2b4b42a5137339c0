"""The uncompressed upload formats, decoder by decoder (no service): rgb as .npy uint8 (H, W, 3),
depth as .npy uint16 in units of camera.depth_scale m (RealSense z16); each decodes to the array the
PNG of the same pixels gives, bit for bit, and every malformed one is a 422 naming the field (413
for too many pixels, from the header alone). Also fsg.grasp_client's encodings of them."""

from __future__ import annotations

import numpy as np
import pytest
from fsg.geometry import CameraIntrinsics, PinholeCamera
from fsg.grasp_client import depth_to_z16, encode_request
from fsg_inference.decode import decode_depth, decode_rgb, header_size
from fsg_inference.errors import ApiError

from .helpers import box_scene, npy_bytes, png_depth, png_rgb

MAX = 1 << 24


@pytest.fixture(scope="module")
def frame():
    rgb, depth = box_scene(seed=5)
    rgb[::7, ::5] = (3, 250, 77)  # not a flat image: every channel varies
    return rgb, depth, depth_to_z16(depth, 0.001)


def npy_header_only(descr: str, shape: tuple, fortran: bool = False) -> bytes:
    """A v1 .npy header with no payload behind it."""
    hdr = f"{{'descr': {descr!r}, 'fortran_order': {fortran}, 'shape': {shape}, }}".encode()
    hdr = hdr + b" " * (118 - len(hdr)) + b"\n"
    return b"\x93NUMPY\x01\x00" + len(hdr).to_bytes(2, "little") + hdr


def refused(fn, status: int, field: str, *words: str) -> ApiError:
    with pytest.raises(ApiError) as ei:
        fn()
    e = ei.value
    assert (e.status, e.field) == (status, field), (e.status, e.field, e.message)
    for w in words:
        assert w.lower() in e.message.lower(), e.message
    assert e.message.startswith(f"{field}:"), e.message
    return e


# ----------------------------------------------------------------------------- rgb .npy

@pytest.mark.parametrize("order", ["C", "F"])
def test_rgb_npy_is_the_png_decode_bit_for_bit(frame, order):
    rgb = frame[0]
    from_png = decode_rgb(png_rgb(rgb), MAX)
    got = decode_rgb(npy_bytes(np.asarray(rgb, order=order)), MAX)
    assert got.dtype == from_png.dtype == np.uint8 and got.shape == from_png.shape == (480, 640, 3)
    assert got.flags.c_contiguous and got.flags.writeable and got.flags.owndata
    assert got.tobytes() == from_png.tobytes()
    assert header_size(npy_bytes(rgb)) == (640, 480)


def test_rgb_npy_from_a_bytearray_is_a_copy(frame):
    """The request's parts are bytearrays: the decoded image must not alias the request body."""
    data = bytearray(npy_bytes(frame[0]))
    got = decode_rgb(data, MAX)
    data[-1] ^= 0xFF
    assert got[-1, -1, -1] == frame[0][-1, -1, -1]


@pytest.mark.parametrize("arr,words", [
    (np.zeros((48, 64, 3), np.float32), ["uint8", "float32"]),
    (np.zeros((48, 64, 3), np.uint16), ["uint8", "uint16"]),
    (np.zeros((48, 64, 3), np.int8), ["uint8", "int8"]),
    (np.zeros((48, 64, 4), np.uint8), ["(h, w, 3)", "(48, 64, 4)"]),
    (np.zeros((48, 64, 1), np.uint8), ["(h, w, 3)", "(48, 64, 1)"]),
    (np.zeros((48, 64), np.uint8), ["(h, w, 3)", "(48, 64)"]),
    (np.zeros((3, 48, 64), np.uint8), ["(h, w, 3)", "(3, 48, 64)"]),  # planar CHW
    (np.zeros((0, 64, 3), np.uint8), ["zero size"]),
])
def test_rgb_npy_wrong_dtype_or_shape(arr, words):
    refused(lambda: decode_rgb(npy_bytes(arr), MAX), 422, "rgb", *words)


def test_rgb_npy_structured_and_object_dtypes_are_refused():
    rec = np.zeros((48, 64), dtype=[("r", "u1"), ("g", "u1"), ("b", "u1")])
    refused(lambda: decode_rgb(npy_bytes(rec), MAX), 422, "rgb", "malformed .npy header")
    sub = npy_header_only("|u1", (48, 64)).replace(b"'|u1'", b"('|u1', (3,))")
    refused(lambda: decode_rgb(sub, MAX), 422, "rgb", "malformed")
    obj = npy_header_only("|O", (48, 64, 3)) + b"\x00" * (48 * 64 * 3 * 8)  # no pickle behind it, never read
    refused(lambda: decode_rgb(obj, MAX), 422, "rgb", "uint8", "object")


def test_rgb_npy_truncated_or_padded_payload(frame):
    data = npy_bytes(frame[0])
    for bad in (data[:-1], data[: len(data) // 2], data + b"\x00"):
        refused(lambda b=bad: decode_rgb(b, MAX), 422, "rgb", ".npy payload", "921600")
    refused(lambda: decode_rgb(data[:9], MAX), 422, "rgb", "truncated .npy header")
    refused(lambda: decode_rgb(data[:40], MAX), 422, "rgb", "truncated")


def test_rgb_npy_too_many_pixels_from_the_header_alone():
    huge = npy_header_only("|u1", (100000, 100000, 3))  # 30 GB claimed, 128 bytes sent
    refused(lambda: decode_rgb(huge, MAX), 413, "rgb", "pixels", "100000x100000")
    assert header_size(huge) == (100000, 100000)
    refused(lambda: decode_rgb(npy_header_only("|u1", (480, 640, 3)), 640 * 480 - 1), 413, "rgb", "pixels")


# ----------------------------------------------------------------------------- depth .npy uint16

@pytest.mark.parametrize("scale", [0.001, 0.0001, 0.00025])
@pytest.mark.parametrize("order", ["C", "F"])
def test_depth_z16_npy_is_the_png_decode_bit_for_bit(frame, scale, order):
    z16 = frame[2]
    from_png = decode_depth(png_depth(z16 * 0.001, 0.001), scale, MAX)  # the PNG of the same uint16 units
    got = decode_depth(npy_bytes(np.asarray(z16, order=order)), scale, MAX)
    assert got.dtype == from_png.dtype == np.float32 and got.shape == (480, 640)
    assert got.flags.c_contiguous and got.flags.writeable
    assert got.tobytes() == from_png.tobytes()
    assert (got == 0).sum() == (z16 == 0).sum() > 0  # zero units stay invalid (0 m)


def test_depth_z16_npy_with_a_channel_axis(frame):
    z16 = frame[2]
    assert decode_depth(npy_bytes(z16[..., None]), 0.001, MAX).tobytes() == \
        decode_depth(npy_bytes(z16), 0.001, MAX).tobytes()


@pytest.mark.parametrize("arr,words", [
    (np.zeros((48, 64), np.int16), ["float32 metres or uint16", "int16"]),
    (np.zeros((48, 64), np.uint32), ["uint16", "uint32"]),
    (np.zeros((48, 64), np.float64), ["float32", "float64"]),
    (np.zeros((48, 64), ">u2"), ["uint16", ">u2"]),  # big-endian
    (np.zeros((48, 64, 3), np.uint16), ["2-d (h, w)", "(48, 64, 3)"]),
    (np.zeros((48 * 64,), np.uint16), ["2-d (h, w)", "(3072,)"]),
    (np.zeros((48, 0), np.uint16), ["zero size"]),
])
def test_depth_npy_wrong_dtype_or_shape(arr, words):
    refused(lambda: decode_depth(npy_bytes(arr), 0.001, MAX), 422, "depth", *words)


def test_depth_npy_structured_and_object_dtypes_are_refused():
    rec = np.zeros((48, 64), dtype=[("z", "<u2")])
    refused(lambda: decode_depth(npy_bytes(rec), 0.001, MAX), 422, "depth", "malformed .npy header")
    obj = npy_header_only("|O", (48, 64)) + b"\x00" * (48 * 64 * 8)
    refused(lambda: decode_depth(obj, 0.001, MAX), 422, "depth", "uint16", "object")


def test_depth_z16_npy_truncated_or_padded_payload(frame):
    data = npy_bytes(frame[2])
    for bad in (data[:-1], data[:200], data + b"\x00\x00"):
        refused(lambda b=bad: decode_depth(b, 0.001, MAX), 422, "depth", ".npy payload", "614400")


def test_depth_z16_npy_too_many_pixels_from_the_header_alone():
    huge = npy_header_only("<u2", (100000, 100000))
    refused(lambda: decode_depth(huge, 0.001, MAX), 413, "depth", "pixels", "100000x100000")


# ----------------------------------------------------------------------------- fsg.grasp_client

def test_depth_to_z16_rounds_and_zeroes_invalid():
    d = np.array([[0.0, 0.0004, 0.0006, 1.2344, 1.2346], [np.nan, np.inf, -0.5, 65.6, 65.535]], np.float32)
    assert depth_to_z16(d, 0.001).tolist() == [[0, 0, 1, 1234, 1235], [0, 0, 0, 0, 65535]]
    assert depth_to_z16(np.full((2, 2), 6.5535, np.float32), 0.0001).tolist() == [[65535] * 2] * 2


@pytest.mark.parametrize("rgb_format,depth_format", [("png", "npy"), ("npy", "npy"), ("npy", "npy16"),
                                                     ("png", "png"), ("npy", "png")])
def test_client_encodings_decode_to_the_frame(frame, rgb_format, depth_format):
    rgb, depth, z16 = frame
    scale = 0.00025
    cam = PinholeCamera(CameraIntrinsics(609.7, 608.6, 324.0, 227.5, 640, 480, scale))
    files = encode_request(rgb, depth, cam, rgb_format=rgb_format, depth_format=depth_format)
    assert files["rgb"][0] == f"rgb.{rgb_format}" and files["depth"][0].endswith(".png" if depth_format == "png"
                                                                                  else ".npy")
    assert decode_rgb(files["rgb"][1], MAX).tobytes() == rgb.tobytes()
    got = decode_depth(files["depth"][1], scale, MAX)
    if depth_format == "npy":  # float32 metres, as sent
        assert got.tobytes() == np.where(depth > 0, depth, 0).astype(np.float32).tobytes()
    else:  # the same uint16 units whether .npy or PNG
        units = depth_to_z16(depth, scale)
        assert got.tobytes() == (units.astype(np.float32) * np.float32(scale)).tobytes()
        assert np.abs(got - depth)[depth > 0].max() <= scale / 2 + 1e-6


def test_client_default_is_png_rgb_and_float32_npy_depth(frame):
    rgb, depth, _ = frame
    files = encode_request(rgb, depth, PinholeCamera(CameraIntrinsics(609.7, 608.6, 324.0, 227.5)))
    assert files["rgb"][0] == "rgb.png" and files["rgb"][1].startswith(b"\x89PNG")
    assert files["depth"][0] == "depth.npy" and files["depth"][1] == npy_bytes(depth.astype(np.float32))


def test_client_refuses_unknown_formats_and_non_uint8_npy_rgb(frame):
    rgb, depth, _ = frame
    cam = PinholeCamera(CameraIntrinsics(609.7, 608.6, 324.0, 227.5))
    with pytest.raises(ValueError, match="rgb_format"):
        encode_request(rgb, depth, cam, rgb_format="jpeg")
    with pytest.raises(ValueError, match="depth_format"):
        encode_request(rgb, depth, cam, depth_format="npy32")
    with pytest.raises(ValueError, match="uint8"):
        encode_request(rgb.astype(np.float32), depth, cam, rgb_format="npy")
