"""`T_world_camera` from images of a board lying on the table (`fsg calibrate`), and the
calibration file the camera node reads.

The camera is fixed and the board lies still on the table, so every image sees the same board
pose: the board points of all images are stacked into one PnP problem (OpenCV `solvePnP`,
IPPE for the planar start, then Levenberg-Marquardt refinement). Each image is also solved alone,
and its pose's distance to the joint one (mm, deg) is reported as a consistency check.

Frames (README "Conventions"): board frame of `fsg.camera.board` (origin the pattern's top-left
corner, x along its first row, y down its columns, z into the board); camera frame OpenCV
optical; world frame z up, table top z = 0. Where the board lies is given as `board_pose(xyz,
yaw_deg, origin)`: the board's centre (origin="centre") or its pattern corner (origin="corner")
at world `xyz` (metres, z = the board's top: the table plus its thickness), its x axis at `yaw_deg`
from world x (counter-clockwise seen from above), face up. T_world_camera = T_world_board @
inv(T_camera_board).

Calibration file (JSON, `write_calibration` / `read_calibration`): schema_version 1,
`T_world_camera` (row-major 4x4, p_world = T p_camera, metres), `intrinsics` {fx, fy, cx, cy (px),
width, height}, `dist_coeffs`, `camera_id`, `board` (BoardSpec), `T_world_board`,
`reprojection_rms_px`, `reprojection_max_px`, `points`, per-image `images` [{source, points,
rms_px, pose_diff_mm, pose_diff_deg}], `created_at` (ISO 8601 UTC).
"""

from __future__ import annotations

import json
import logging
import math
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..geometry import CameraIntrinsics, GeometryError, check_rigid
from .board import BoardSpec, detect
from .source import CameraInputError, read_json_file

log = logging.getLogger("fsg.camera.calibration")
SCHEMA_VERSION = 1
MIN_POINTS = 6


def board_pose(xyz=(0.0, 0.0, 0.0), yaw_deg: float = 0.0, origin: str = "centre",
               spec: BoardSpec | None = None) -> np.ndarray:
    """T_world_board (4x4, metres) of a board lying face up (module docstring)."""
    if origin not in ("centre", "corner"):
        raise CameraInputError(f"board origin must be centre or corner, got {origin!r}")
    xyz = np.asarray(xyz, np.float64)
    if xyz.shape != (3,) or not np.all(np.isfinite(xyz)) or not math.isfinite(yaw_deg):
        raise CameraInputError(f"board position must be 3 finite numbers (m) and yaw finite (deg), got {xyz} {yaw_deg}")
    c, s = math.cos(math.radians(yaw_deg)), math.sin(math.radians(yaw_deg))
    R = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1.0]]) @ np.diag([1.0, -1.0, -1.0])
    T = np.eye(4)
    T[:3, :3] = R
    centre = np.zeros(3)
    if origin == "centre":
        w, h = (spec or BoardSpec()).size_m
        centre = np.array([w / 2, h / 2, 0.0])
    T[:3, 3] = xyz - R @ centre
    return T


def pose_difference(A: np.ndarray, B: np.ndarray) -> tuple[float, float]:
    """(translation difference in mm, rotation angle between them in deg) of two 4x4 poses."""
    dt = float(np.linalg.norm(A[:3, 3] - B[:3, 3])) * 1000.0
    c = (np.trace(A[:3, :3].T @ B[:3, :3]) - 1.0) / 2.0
    return dt, math.degrees(math.acos(max(-1.0, min(1.0, c))))


def _pose(rvec, tvec) -> np.ndarray:
    import cv2
    T = np.eye(4)
    T[:3, :3] = cv2.Rodrigues(np.asarray(rvec, np.float64).reshape(3))[0]
    T[:3, 3] = np.asarray(tvec, np.float64).reshape(3)
    return T


def _solve(obj: np.ndarray, img: np.ndarray, K: np.ndarray, dist: np.ndarray):
    import cv2
    ok, rvec, tvec = cv2.solvePnP(obj, img, K, dist, flags=cv2.SOLVEPNP_IPPE)
    if not ok:
        ok, rvec, tvec = cv2.solvePnP(obj, img, K, dist, flags=cv2.SOLVEPNP_ITERATIVE)
    if not ok:
        raise CameraInputError("solvePnP found no board pose (degenerate points?)")
    rvec, tvec = cv2.solvePnPRefineLM(obj, img, K, dist, rvec, tvec)
    proj, _ = cv2.projectPoints(obj, rvec, tvec, K, dist)
    err = np.linalg.norm(proj.reshape(-1, 2) - img, axis=1)
    return _pose(rvec, tvec), err


@dataclass
class Calibration:
    """The result (module docstring); lengths in metres, errors in px / mm / deg."""

    T_world_camera: np.ndarray
    intrinsics: CameraIntrinsics
    dist_coeffs: list[float]
    board: BoardSpec
    T_world_board: np.ndarray
    T_camera_board: np.ndarray
    reprojection_rms_px: float
    reprojection_max_px: float
    points: int
    images: list[dict] = field(default_factory=list)
    camera_id: str = ""
    created_at: str = ""

    def summary(self) -> str:
        T = self.T_world_camera
        tilt = math.degrees(math.acos(max(-1.0, min(1.0, -T[2, 2]))))  # optical axis vs straight down
        lines = [f"board {self.board.kind} {self.board.squares[0]}x{self.board.squares[1]}: {self.points} points "
                 f"in {sum(1 for i in self.images if i['points'])}/{len(self.images)} images",
                 f"reprojection error: rms {self.reprojection_rms_px:.3f} px, max {self.reprojection_max_px:.3f} px",
                 f"camera in the world: x {T[0, 3]:+.4f} y {T[1, 3]:+.4f} z {T[2, 3]:+.4f} m, "
                 f"optical axis {tilt:.2f} deg from straight down"]
        for im in self.images:
            if im["points"]:
                lines.append(f"  {im['source']}: {im['points']} points, rms {im['rms_px']:.3f} px, alone "
                             f"{im['pose_diff_mm']:.2f} mm / {im['pose_diff_deg']:.3f} deg from the joint pose")
            else:
                lines.append(f"  {im['source']}: no board found (skipped)")
        return "\n".join(lines)


def calibrate(images: list[tuple[str, np.ndarray]], intrinsics: CameraIntrinsics, spec: BoardSpec,
              T_world_board: np.ndarray, dist_coeffs=None, camera_id: str = "") -> Calibration:
    """Calibrate from (source name, RGB or grey uint8 image) pairs of one fixed camera with
    `intrinsics` (px). CameraInputError names the image or the problem; images without the
    board are skipped (and listed), at least MIN_POINTS points in all are needed."""
    if not images:
        raise CameraInputError("calibration needs at least one image")
    K = intrinsics.K
    dist = np.zeros(5) if dist_coeffs is None else np.asarray(dist_coeffs, np.float64).reshape(-1)
    if dist.size not in (4, 5, 8, 12, 14) or not np.all(np.isfinite(dist)):
        raise CameraInputError(f"dist_coeffs must be 4, 5, 8, 12 or 14 finite numbers, got {dist.tolist()}")
    try:
        T_world_board = check_rigid(T_world_board, "T_world_board")
    except GeometryError as exc:
        raise CameraInputError(str(exc)) from None
    board = spec.build()
    per: list[tuple[str, np.ndarray, np.ndarray]] = []
    for name, img in images:
        if not isinstance(img, np.ndarray) or img.dtype != np.uint8 or img.ndim not in (2, 3):
            raise CameraInputError(f"{name}: must be an 8-bit grey or RGB image")
        if (img.shape[1], img.shape[0]) != (intrinsics.width, intrinsics.height):
            raise CameraInputError(f"{name}: image is {img.shape[1]}x{img.shape[0]}, the intrinsics are for "
                                   f"{intrinsics.width}x{intrinsics.height}")
        obj, pix = detect(spec, board, img)
        per.append((name, obj, pix))
        if len(obj) == 0:
            log.warning("%s: no %s board found (check the board options: %s)", name, spec.kind, spec.to_json())
    found = [(n, o, p) for n, o, p in per if len(o) >= MIN_POINTS]
    n_points = sum(len(o) for _, o, _ in found)
    if not found:
        raise CameraInputError(f"no image shows at least {MIN_POINTS} points of the {spec.kind} board "
                               f"({spec.squares[0]}x{spec.squares[1]}, {spec.dictionary}): check the board "
                               "options, the lighting and that the whole board is in view")
    obj_all = np.concatenate([o for _, o, _ in found])
    pix_all = np.concatenate([p for _, _, p in found])
    T_cb, err = _solve(obj_all, pix_all, K, dist)
    report = []
    for name, obj, pix in per:
        entry = {"source": name, "points": int(len(obj) if len(obj) >= MIN_POINTS else 0)}
        if entry["points"]:
            T_i, e_i = _solve(obj, pix, K, dist)
            dmm, ddeg = pose_difference(T_i, T_cb)
            entry.update(rms_px=float(np.sqrt(np.mean(e_i ** 2))), pose_diff_mm=dmm, pose_diff_deg=ddeg)
        report.append(entry)
    T_wc = T_world_board @ np.linalg.inv(T_cb)
    return Calibration(T_wc, intrinsics, dist.tolist(), spec, T_world_board, T_cb, float(np.sqrt(np.mean(err ** 2))),
                       float(err.max()), n_points, report, camera_id,
                       time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()))


def write_calibration(path, cal: Calibration) -> Path:
    k = cal.intrinsics
    doc = {"schema_version": SCHEMA_VERSION, "camera_id": cal.camera_id,
           "T_world_camera": np.asarray(cal.T_world_camera).tolist(),
           "intrinsics": {"fx": k.fx, "fy": k.fy, "cx": k.cx, "cy": k.cy, "width": k.width, "height": k.height},
           "dist_coeffs": list(cal.dist_coeffs), "board": cal.board.to_json(),
           "T_world_board": np.asarray(cal.T_world_board).tolist(),
           "reprojection_rms_px": cal.reprojection_rms_px, "reprojection_max_px": cal.reprojection_max_px,
           "points": cal.points, "images": cal.images, "created_at": cal.created_at}
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    tmp = p.with_suffix(p.suffix + ".tmp")
    tmp.write_text(json.dumps(doc, indent=1))
    tmp.replace(p)
    return p


@dataclass
class CalibrationFile:
    """What the camera node needs of a calibration file."""

    T_world_camera: np.ndarray
    intrinsics: tuple[float, float, float, float, int, int] | None  # fx, fy, cx, cy (px), width, height
    camera_id: str
    reprojection_rms_px: float | None


def read_calibration(path) -> CalibrationFile:
    """Read a calibration file; CameraInputError names the file and the field."""
    p = Path(path)
    doc = read_json_file(p, "calibration", object_hint="")
    if doc.get("schema_version", SCHEMA_VERSION) != SCHEMA_VERSION:
        raise CameraInputError(f"{p}: schema_version {doc.get('schema_version')!r} unsupported (this reads {SCHEMA_VERSION})")
    if "T_world_camera" not in doc:
        raise CameraInputError(f"{p}: T_world_camera missing")
    try:
        T = check_rigid(np.asarray(doc["T_world_camera"], dtype=np.float64))
    except (GeometryError, ValueError, TypeError) as exc:
        raise CameraInputError(f"{p}: T_world_camera: {exc}") from None
    intr = None
    k = doc.get("intrinsics")
    if k is not None:
        try:
            intr = (float(k["fx"]), float(k["fy"]), float(k["cx"]), float(k["cy"]), int(k["width"]), int(k["height"]))
        except (KeyError, TypeError, ValueError) as exc:
            raise CameraInputError(f"{p}: intrinsics: needs fx, fy, cx, cy, width, height ({exc!r})") from None
    rms = doc.get("reprojection_rms_px")
    return CalibrationFile(T, intr, str(doc.get("camera_id", "")), float(rms) if isinstance(rms, (int, float)) else None)
