"""Cameras of a real cell: frame sources, the camera node and the extrinsic calibration.

- `source`: the `FrameSource` interface every driver follows and its errors.
- `replay`: `ReplaySource`, a recorded directory played at its rate (looping), the layout's
  reader and writer, and the export from `fsg data generate` output.
- `realsense`: `RealSenseSource` on `pyrealsense2` (optional extra `realsense`).
- `node`: `CameraNode`, which serves a source on Zenoh in the binary layout of `fsg.frames`
  (`fsg/<cell>/camera/<id>/frame`: queryable for the latest frame, optional periodic puts) with a
  liveliness token while it streams, and reconnects when the device is lost.
- `calibration`: ChArUco / AprilTag boards, `T_world_camera` from board images, the calibration
  file the node reads.
- `cli`: `fsg camera run|export-replay|board` and `fsg calibrate`.

Frames and units follow `fsg.geometry` (README "Conventions"): pixels x right / y down, camera
frame = OpenCV optical frame (x right, y down, z forward), metres; world frame z up, table z = 0;
`T_world_camera` is a row-major 4x4 with p_world = T p_camera.
"""
