"""Grasp geometry (public API: import from `fsg.geometry`): grasps in pixels (paper Eq. 2) and in
the world (Eq. 1), grasp rectangles and the Cornell / GG-CNN match, the pinhole camera, the
pixel -> world transform (Eq. 3) and a robust table-plane fit.

Conventions (README "Conventions"):
- Pixel frame: x right, y down, origin top-left of the full image. A grasp angle theta is the
  direction of the closing line (through both fingertips), radians in (-pi/2, pi/2], measured
  from the image x axis counter-clockwise *as the image is viewed*: the unit vector of the
  closing line in pixel coordinates is (cos theta, -sin theta).
- Camera frame: OpenCV optical frame (x right, y down, z forward), metres.
- World frame: z up, metres; the table plane is z = 0 unless a plane is given.
- Table plane (camera frame): n . p + d = 0 with |n| = 1, oriented so the camera origin is on
  the positive side (d > 0); the height of a point p above the table is n . p + d.

Modules: `angles`, `grasps` (PixelGrasp, WorldGrasp, GraspRectangle), `polygons`, `matching`
(IoU, grasp_match), `pinhole` (CameraIntrinsics, PinholeCamera), `pixel_world` (Eq. 3, widths),
`table_plane` (TablePlane, fit_table_plane, measured_height), `validation` (GeometryError).
"""

from .angles import HALF_PI, angle_difference, wrap_angle
from .grasps import GraspRectangle, PixelGrasp, WorldGrasp
from .matching import any_match, grasp_match, rectangle_iou
from .pinhole import CameraIntrinsics, D435_640x480, PinholeCamera
from .pixel_world import pixel_grasp_to_world, width_m_to_px, width_px_to_m, world_grasp_to_pixel
from .table_plane import TablePlane, fit_table_plane, measured_height, table_depth_at
from .validation import GeometryError, check_rigid, validate_depth

__all__ = [
    "HALF_PI", "angle_difference", "wrap_angle", "GraspRectangle", "PixelGrasp", "WorldGrasp", "any_match",
    "grasp_match", "rectangle_iou", "D435_640x480", "CameraIntrinsics", "PinholeCamera", "pixel_grasp_to_world",
    "width_m_to_px", "width_px_to_m", "world_grasp_to_pixel", "TablePlane", "fit_table_plane", "measured_height",
    "table_depth_at", "GeometryError", "check_rigid", "validate_depth",
]
