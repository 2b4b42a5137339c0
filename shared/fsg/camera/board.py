"""Calibration boards (OpenCV aruco): their description, detection, and rendering.

Board frame (OpenCV's object points): origin at the top-left corner of the printed pattern, x
along its first row (to the right on the print), y down its columns, z into the board; metres.
Lying face up on the table, the board's z points down into it.

Two kinds:
- `charuco`: a ChArUco board, `squares` (columns x rows) of `square_m` with aruco markers of
  `marker_m` in the white squares (default 8 x 5 of 50 mm, 37 mm markers, DICT_4X4_50: 400 x 250 mm,
  fits A3); the points are the inner chessboard corners (sub-pixel).
- `aprilgrid`: a grid board of AprilTags, `squares` = tags (columns x rows) of `marker_m` with
  `separation_m` between them (default 4 x 3 tags of 80 mm, 20 mm apart, DICT_APRILTAG_36h11); the
  points are the tags' corners.

`render_view` draws a board seen by a pinhole camera at a known pose (the tests' ground truth, and
a way to check a set-up before printing): the board image is warped by the exact homography
K [r1 r2 t] of the pose, supersampled 4x and averaged down.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np

from .source import CameraInputError, read_json_file

KINDS = ("charuco", "aprilgrid")


def _aruco():
    import cv2
    return cv2.aruco


@dataclass(frozen=True)
class BoardSpec:
    """A printed board (module docstring); lengths in metres."""

    kind: str = "charuco"
    squares: tuple[int, int] = (8, 5)
    square_m: float = 0.05
    marker_m: float = 0.037
    dictionary: str = "DICT_4X4_50"
    separation_m: float = 0.0
    legacy: bool = False  # ChArUco boards printed by OpenCV < 4.6 (marker in the top-left square)

    @classmethod
    def default(cls, kind: str) -> BoardSpec:
        if kind == "aprilgrid":
            return cls("aprilgrid", (4, 3), 0.0, 0.08, "DICT_APRILTAG_36h11", 0.02)
        if kind == "charuco":
            return cls()
        raise CameraInputError(f"board kind must be one of {', '.join(KINDS)}, got {kind!r}")

    def __post_init__(self):
        if self.kind not in KINDS:
            raise CameraInputError(f"board.kind must be one of {', '.join(KINDS)}, got {self.kind!r}")
        sx, sy = self.squares
        if not (isinstance(sx, int) and isinstance(sy, int)) or sx < 2 or sy < 2:
            raise CameraInputError(f"board.squares must be two integers >= 2 (columns x rows), got {self.squares}")
        if not hasattr(_aruco(), self.dictionary) or not self.dictionary.startswith("DICT_"):
            raise CameraInputError(f"board.dictionary {self.dictionary!r} is not an OpenCV aruco dictionary "
                                   "(e.g. DICT_4X4_50, DICT_5X5_100, DICT_APRILTAG_36h11)")
        for name in ("marker_m",) + (("square_m",) if self.kind == "charuco" else ("separation_m",)):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v >= 0) or (name != "separation_m" and v <= 0):
                raise CameraInputError(f"board.{name} must be a positive length in metres, got {v!r}")
        if self.kind == "charuco" and self.marker_m >= self.square_m:
            raise CameraInputError(f"board.marker_m ({self.marker_m}) must be smaller than board.square_m "
                                   f"({self.square_m})")
        n_markers = sx * sy // 2 if self.kind == "charuco" else sx * sy
        size = _aruco().getPredefinedDictionary(getattr(_aruco(), self.dictionary)).bytesList.shape[0]
        if n_markers > size:
            raise CameraInputError(f"board.dictionary {self.dictionary} has {size} markers, the board needs {n_markers}")

    @property
    def size_m(self) -> tuple[float, float]:
        """Width and height of the pattern (m)."""
        sx, sy = self.squares
        if self.kind == "charuco":
            return sx * self.square_m, sy * self.square_m
        return sx * self.marker_m + (sx - 1) * self.separation_m, sy * self.marker_m + (sy - 1) * self.separation_m

    def build(self):
        """The cv2.aruco board object."""
        a = _aruco()
        d = a.getPredefinedDictionary(getattr(a, self.dictionary))
        if self.kind == "charuco":
            b = a.CharucoBoard(tuple(self.squares), self.square_m, self.marker_m, d)
            b.setLegacyPattern(self.legacy)
            return b
        return a.GridBoard(tuple(self.squares), self.marker_m, self.separation_m, d)

    def to_json(self) -> dict:
        return {**asdict(self), "squares": list(self.squares)}

    @classmethod
    def from_json(cls, d: dict, where: str = "board") -> BoardSpec:
        if not isinstance(d, dict):
            raise CameraInputError(f"{where}: must be a JSON object")
        unknown = set(d) - set(cls.__dataclass_fields__)
        if unknown:
            raise CameraInputError(f"{where}: unknown field(s) {', '.join(sorted(unknown))}")
        base = cls.default(d.get("kind", "charuco"))
        fields = {**asdict(base), **d}
        sq = fields["squares"]
        if not (isinstance(sq, (list, tuple)) and len(sq) == 2):
            raise CameraInputError(f"{where}.squares must be [columns, rows], got {sq!r}")
        fields["squares"] = tuple(sq)
        try:
            return cls(**fields)
        except CameraInputError as exc:
            raise CameraInputError(f"{where}: {exc}") from None


def load_board_file(path) -> BoardSpec:
    return BoardSpec.from_json(read_json_file(path, "board"), str(path))


def detect(spec: BoardSpec, board, image: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Board points found in one image: (N, 3) board-frame points (m), (N, 2) pixels (float64)."""
    import cv2
    a = _aruco()
    gray = image if image.ndim == 2 else cv2.cvtColor(image, cv2.COLOR_RGB2GRAY)
    if spec.kind == "charuco":
        corners, ids, _mc, _mi = a.CharucoDetector(board).detectBoard(gray)
    else:
        params = a.DetectorParameters()
        params.cornerRefinementMethod = a.CORNER_REFINE_APRILTAG  # 0.06-0.08 px on renders; SUBPIX 0.25
        corners, ids, _rej = a.ArucoDetector(board.getDictionary(), params).detectMarkers(gray)
    if ids is None or len(ids) == 0:
        return np.zeros((0, 3)), np.zeros((0, 2))
    obj, img = board.matchImagePoints(corners, ids)
    if obj is None or len(obj) == 0:
        return np.zeros((0, 3)), np.zeros((0, 2))
    return obj.reshape(-1, 3).astype(np.float64), img.reshape(-1, 2).astype(np.float64)


def board_image(spec: BoardSpec, px_per_m: float, margin_m: float = 0.0) -> tuple[np.ndarray, float]:
    """The printable board, uint8 grey, at `px_per_m` (rounded so that a square / tag is a whole
    number of pixels); returns (image, margin in px). Board point (X, Y) is at pixel
    (margin + X * scale - 0.5, margin + Y * scale - 0.5), pixel centres at integers."""
    unit = spec.square_m if spec.kind == "charuco" else spec.marker_m
    ppu = max(int(round(unit * px_per_m)), 8)
    scale = ppu / unit
    w, h = spec.size_m
    m = int(round(margin_m * scale))
    size = (int(round(w * scale)) + 2 * m, int(round(h * scale)) + 2 * m)
    img = spec.build().generateImage(size, marginSize=m, borderBits=1)
    return img, float(m)


def render_view(spec: BoardSpec, K: np.ndarray, T_camera_board: np.ndarray, size: tuple[int, int],
                background: np.ndarray | None = None, noise_sigma: float = 0.0, seed: int = 0,
                supersample: int = 4, blur_sigma: float = 0.7) -> np.ndarray:
    """An (H, W, 3) uint8 RGB image of the board at pose `T_camera_board` (4x4, board -> camera,
    metres) seen by intrinsics `K` (3x3, px), on `background` (default a mid-grey table), blurred
    by a Gaussian lens spread of `blur_sigma` px, with Gaussian pixel noise of `noise_sigma` grey
    levels."""
    import cv2
    w, h = size
    s = supersample
    Ks = np.diag([s, s, 1.0]) @ K
    Ks[0, 2] += (s - 1) / 2.0  # pixel centres: x_s = s x + (s - 1) / 2
    Ks[1, 2] += (s - 1) / 2.0
    R, t = T_camera_board[:3, :3], T_camera_board[:3, 3]
    # pixels per metre of the printed board: at least 2 print pixels per rendered pixel
    z = max(float(t[2]), 1e-3)
    px_per_m = max(2.0 * s * K[0, 0] / z, 2000.0)
    img, margin = board_image(spec, px_per_m, margin_m=0.01)
    unit = spec.square_m if spec.kind == "charuco" else spec.marker_m
    scale = max(int(round(unit * px_per_m)), 8) / unit
    A = np.array([[1 / scale, 0, (0.5 - margin) / scale], [0, 1 / scale, (0.5 - margin) / scale], [0, 0, 1]])
    H = Ks @ np.column_stack([R[:, 0], R[:, 1], t]) @ A
    big = (w * s, h * s)
    warped = cv2.warpPerspective(img, H, big, flags=cv2.INTER_LINEAR,
                                 borderMode=cv2.BORDER_CONSTANT, borderValue=0)
    mask = cv2.warpPerspective(np.full(img.shape, 255, np.uint8), H, big, flags=cv2.INTER_LINEAR,
                               borderMode=cv2.BORDER_CONSTANT, borderValue=0)
    if background is None:
        bg = np.full((h * s, w * s), 110, np.uint8)
    else:
        bg = cv2.resize(cv2.cvtColor(background, cv2.COLOR_RGB2GRAY) if background.ndim == 3 else background,
                        big, interpolation=cv2.INTER_LINEAR)
    a = mask.astype(np.float32) / 255.0
    out = a * warped.astype(np.float32) + (1 - a) * bg.astype(np.float32)
    out = cv2.resize(out, (w, h), interpolation=cv2.INTER_AREA)
    if blur_sigma > 0:
        out = cv2.GaussianBlur(out, (0, 0), blur_sigma)
    if noise_sigma > 0:
        out = out + np.random.default_rng(seed).normal(0, noise_sigma, out.shape)
    grey = np.clip(np.round(out), 0, 255).astype(np.uint8)
    return np.repeat(grey[..., None], 3, axis=2)
