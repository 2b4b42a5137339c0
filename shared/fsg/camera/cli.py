"""`fsg camera run|export-replay|record|board` and `fsg calibrate` (registered by fsg.cli).

Exit status: 0 done; 1 the node stopped on an error, or the calibration is worse than
--max-rms-px; 2 bad input (the message names the file or the option).
"""

from __future__ import annotations

import argparse
import logging
import sys

log = logging.getLogger("fsg.camera")
DEFAULT_CONNECT = "tcp/127.0.0.1:7447"


def _zenoh_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--cell", default="cell1", help="cell name (default cell1)")
    p.add_argument("--mode", choices=["peer", "client"], default="peer", help="Zenoh mode (client: via a router)")
    p.add_argument("--listen", action="append", default=None, metavar="ENDPOINT", help="Zenoh listen endpoint, repeatable")
    p.add_argument("--connect", action="append", default=None, metavar="ENDPOINT",
                   help=f"Zenoh endpoint to connect to, repeatable (default {DEFAULT_CONNECT} when no --listen is given)")
    p.add_argument("--multicast-scouting", action="store_true", help="enable multicast scouting")


def _board_args(p: argparse.ArgumentParser) -> None:
    g = p.add_argument_group("board (fsg.camera.board; or --board-file written by `fsg camera board`)")
    g.add_argument("--board-file", default=None, metavar="JSON")
    g.add_argument("--board", dest="board_kind", choices=["charuco", "aprilgrid"], default="charuco")
    g.add_argument("--squares", default=None, metavar="CxR", help="squares (charuco) or tags (aprilgrid), e.g. 8x5")
    g.add_argument("--square-mm", type=float, default=None, help="charuco square side (mm)")
    g.add_argument("--marker-mm", type=float, default=None, help="marker / tag side (mm)")
    g.add_argument("--separation-mm", type=float, default=None, help="aprilgrid gap between tags (mm)")
    g.add_argument("--dictionary", default=None, help="OpenCV aruco dictionary, e.g. DICT_4X4_50, DICT_APRILTAG_36h11")
    g.add_argument("--legacy", action="store_true", help="ChArUco printed by OpenCV < 4.6")


def _board_spec(args):
    from .board import BoardSpec, load_board_file
    from .source import CameraInputError
    if args.board_file:
        return load_board_file(args.board_file)
    fields = BoardSpec.default(args.board_kind).to_json()
    if args.squares:
        try:
            fields["squares"] = [int(v) for v in args.squares.lower().split("x")]
        except ValueError:
            raise CameraInputError(f"--squares must look like 8x5, got {args.squares!r}") from None
    for opt, key in (("square_mm", "square_m"), ("marker_mm", "marker_m"), ("separation_mm", "separation_m")):
        if getattr(args, opt) is not None:
            fields[key] = getattr(args, opt) / 1000.0
    if args.dictionary:
        fields["dictionary"] = args.dictionary
    fields["legacy"] = bool(args.legacy)
    return BoardSpec.from_json(fields, "board options")


def _floats(text: str, n: int | None, what: str) -> list[float]:
    from .source import CameraInputError
    try:
        vals = [float(v) for v in text.split(",")]
    except ValueError:
        raise CameraInputError(f"{what} must be comma-separated numbers, got {text!r}") from None
    if n is not None and len(vals) != n:
        raise CameraInputError(f"{what} needs {n} numbers, got {len(vals)}")
    return vals


def register(subparsers) -> None:
    cam = subparsers.add_parser("camera", help="camera node (RealSense or a replay) on Zenoh, recordings, boards")
    sub = cam.add_subparsers(dest="camera_command", metavar="SUBCOMMAND")

    run = sub.add_parser("run", help="serve a camera on fsg/<cell>/camera/<id>/frame until SIGTERM / Ctrl-C")
    run.add_argument("--driver", choices=["realsense", "replay"], required=True)
    run.add_argument("dir", nargs="?", default=None, help="replay: the recorded directory")
    run.add_argument("--id", dest="camera_id", default="cam0", help="camera id (at most 8 characters)")
    _zenoh_args(run)
    run.add_argument("--publish-hz", type=float, default=0.0, help="also put frames at this rate (0: queryable only)")
    run.add_argument("--calibration", default=None, metavar="JSON", help="`fsg calibrate` file: T_world_camera")
    run.add_argument("--width", type=int, default=640)
    run.add_argument("--height", type=int, default=480)
    run.add_argument("--fps", type=float, default=None, help="realsense: stream rate (default 30); replay: playback rate")
    run.add_argument("--serial", default=None, help="realsense: device serial number (default the first)")
    run.add_argument("--device-filters", action="store_true",
                     help="realsense: the device's depth post-processing; the frames say so and the service "
                          "skips its own depth filters for them")
    run.add_argument("--no-loop", action="store_true", help="replay: stop at the end")
    run.add_argument("--duration", type=float, default=None, help="stop after this many seconds")
    run.set_defaults(func=_cmd_run)

    ex = sub.add_parser("export-replay", help="write `fsg data generate` scenes as a replay directory")
    ex.add_argument("data", help="dataset directory (manifest.json + shards)")
    ex.add_argument("out", help="replay directory to write")
    ex.add_argument("--limit", type=int, default=None, help="first N scenes (default all)")
    ex.add_argument("--fps", type=float, default=10.0, help="playback rate written to the stamps (default 10)")
    ex.add_argument("--depth-scale", type=float, default=0.001, help="metres per uint16 unit (default 0.001)")
    ex.add_argument("--ideal-depth", action="store_true", help="the true depth instead of the sensor's")
    ex.set_defaults(func=_cmd_export)

    rec = sub.add_parser("record", help="query frames of a running camera (node or sim executor) into a replay directory")
    rec.add_argument("out")
    rec.add_argument("--id", dest="camera_id", default="cam0")
    _zenoh_args(rec)
    rec.add_argument("--frames", type=int, default=10)
    rec.add_argument("--interval", type=float, default=0.1, help="seconds between queries")
    rec.add_argument("--timeout", type=float, default=10.0, help="seconds to wait for each frame")
    rec.set_defaults(func=_cmd_record)

    bd = sub.add_parser("board", help="write a calibration board to print (PNG) and its board file (JSON)")
    bd.add_argument("--out", required=True, help="PNG path; the board file is written beside it (.json)")
    bd.add_argument("--dpi", type=float, default=300.0)
    bd.add_argument("--margin-mm", type=float, default=10.0)
    _board_args(bd)
    bd.set_defaults(func=_cmd_board)
    cam.set_defaults(func=lambda a: (cam.print_help(), 2)[1])

    cal = subparsers.add_parser("calibrate", help="T_world_camera from images of a board lying on the table")
    cal.add_argument("images", nargs="*", help="colour images (PNG / JPEG) of the board; needs --camera")
    cal.add_argument("--camera", default=None, metavar="JSON", help="intrinsics: the POST /grasp camera JSON")
    cal.add_argument("--replay", default=None, metavar="DIR", help="use the rgb.png + camera.json of a replay directory")
    cal.add_argument("--from-camera", action="store_true", help="query frames of a running camera node over Zenoh")
    cal.add_argument("--frames", type=int, default=5, help="--from-camera: frames to take")
    cal.add_argument("--id", dest="camera_id", default="cam0", help="camera id (recorded in the file; --from-camera)")
    _zenoh_args(cal)
    _board_args(cal)
    cal.add_argument("--board-xyz", default="0,0,0", help="where the board lies: world x,y,z (m; z = its top), default 0,0,0")
    cal.add_argument("--board-yaw-deg", type=float, default=0.0, help="board x axis from world x, ccw from above (deg)")
    cal.add_argument("--board-origin", choices=["centre", "corner"], default="centre",
                     help="--board-xyz is the board's centre (default) or its pattern's top-left corner")
    cal.add_argument("--dist", default=None, help="distortion coefficients k1,k2,p1,p2[,k3] (default none)")
    cal.add_argument("--out", default=None, help="calibration file (default calibration-<id>.json)")
    cal.add_argument("--max-rms-px", type=float, default=1.0, help="fail (exit 1, no file) above this reprojection rms")
    cal.set_defaults(func=_cmd_calibrate)


def _guard(fn):
    """Run a command; bad input exits 2 with the message (never a traceback)."""
    from ..geometry import GeometryError
    from .source import CameraInputError
    try:
        return fn()
    except (CameraInputError, GeometryError, ValueError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2


def _conf(args):
    from .node import zenoh_config
    connect = args.connect if (args.connect or args.listen) else [DEFAULT_CONNECT]
    return zenoh_config(args.mode, listen=args.listen, connect=connect, multicast_scouting=args.multicast_scouting)


def _cmd_run(args) -> int:
    return _guard(lambda: _run(args))


def _run(args) -> int:
    import signal
    import threading

    from .calibration import read_calibration
    from .node import CameraNode
    from .source import CameraInputError
    if args.driver == "replay":
        from .replay import ReplaySource
        if not args.dir:
            raise CameraInputError("--driver replay needs the recorded directory: fsg camera run --driver replay DIR")
        source = ReplaySource(args.dir, args.camera_id, fps=args.fps, loop=not args.no_loop)
    else:
        from .realsense import RealSenseSource, import_pyrealsense2
        import_pyrealsense2()  # a clear error now rather than retries
        source = RealSenseSource(args.width, args.height, int(args.fps or 30), args.serial, args.device_filters)
    T = intr = None
    if args.calibration:
        c = read_calibration(args.calibration)
        T, intr = c.T_world_camera, c.intrinsics
        if c.camera_id and c.camera_id != args.camera_id:
            log.warning("camera %s: calibration file %s was made for camera %s", args.camera_id, args.calibration,
                        c.camera_id)
    node = CameraNode(source, args.cell, args.camera_id, _conf(args), publish_hz=args.publish_hz,
                      T_world_camera=T, calib_intrinsics=intr)
    stop = threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.set())
    with node:
        while not stop.wait(0.2):
            if not node.running:
                break
            if args.duration is not None and args.duration > 0:
                args.duration -= 0.2
                if args.duration <= 0:
                    break
    log.info("camera %s: stopped after %d frames (%d reconnections, %d queries, %d puts)", args.camera_id,
             node.frames, node.reconnects, node.queries, node.puts)
    if node.error:
        print(f"error: {node.error}", file=sys.stderr)
        return 2 if node.input_error else 1
    return 0


def _cmd_export(args) -> int:
    from .replay import export_dataset

    def go():
        n = export_dataset(args.data, args.out, args.limit, args.fps, args.depth_scale,
                           "depth_ideal" if args.ideal_depth else "depth")
        print(f"wrote {n} frames to {args.out} ({args.fps:g} Hz)")
        return 0
    return _guard(go)


def _cmd_record(args) -> int:
    def go():
        import time

        import zenoh

        from .. import keys
        from ..frames import decode_frame
        from .replay import write_frame
        from .source import CameraInputError
        key = keys.camera_frame(args.cell, args.camera_id)
        with zenoh.open(_conf(args)) as s:
            for i in range(args.frames):
                frame = None
                for r in s.get(key, timeout=args.timeout):
                    if r.ok is None:
                        raise CameraInputError(f"{key}: {r.err.payload.to_bytes().decode(errors='replace')}")
                    frame = decode_frame(r.ok.payload.to_bytes())
                    break
                if frame is None:
                    print(f"error: no answer on {key} within {args.timeout:g} s", file=sys.stderr)
                    return 1
                write_frame(f"{args.out}/{i:06d}", frame)
                time.sleep(args.interval)
        print(f"wrote {args.frames} frames of {key} to {args.out}")
        return 0
    return _guard(go)


def _cmd_board(args) -> int:
    def go():
        import json
        from pathlib import Path

        import cv2

        from .board import board_image
        spec = _board_spec(args)
        img, _ = board_image(spec, args.dpi / 0.0254, args.margin_mm / 1000.0)
        out = Path(args.out)
        out.parent.mkdir(parents=True, exist_ok=True)
        if not cv2.imwrite(str(out), img):
            raise ValueError(f"{out}: cannot write the image (PNG path?)")
        out.with_suffix(".json").write_text(json.dumps(spec.to_json(), indent=1))
        w, h = spec.size_m
        print(f"wrote {out} ({img.shape[1]}x{img.shape[0]} px at {args.dpi:g} dpi: print at 100 %, the pattern is "
              f"{w * 1000:.0f} x {h * 1000:.0f} mm; measure it) and {out.with_suffix('.json')}")
        return 0
    return _guard(go)


def _cmd_calibrate(args) -> int:
    return _guard(lambda: _calibrate(args))


def _read_image(path: str):
    import cv2

    from .source import CameraInputError
    bgr = cv2.imread(path, cv2.IMREAD_COLOR)
    if bgr is None:
        raise CameraInputError(f"{path}: missing or not a readable image")
    return cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)


def _calibrate(args) -> int:
    import numpy as np

    from ..geometry import CameraIntrinsics
    from .calibration import board_pose, calibrate, write_calibration
    from .replay import list_frames, read_camera_json, read_frame_dir
    from .source import CameraInputError
    spec = _board_spec(args)
    dist = _floats(args.dist, None, "--dist") if args.dist else None
    T_wb = board_pose(_floats(args.board_xyz, 3, "--board-xyz"), args.board_yaw_deg, args.board_origin, spec)
    sources = sum(bool(x) for x in (args.images, args.replay, args.from_camera))
    if sources != 1:
        raise CameraInputError("give exactly one of: IMAGES (with --camera), --replay DIR, --from-camera")
    images, intr = [], None
    if args.images:
        if not args.camera:
            raise CameraInputError("IMAGES need the intrinsics: --camera camera.json (fx, fy, cx, cy)")
        cam = read_camera_json(args.camera)
        images = [(p, _read_image(p)) for p in args.images]
        h, w = images[0][1].shape[:2]
        intr = CameraIntrinsics(*cam["intrinsics"], w, h, cam["depth_scale"])
    elif args.replay:
        frames = [read_frame_dir(d) for d in list_frames(args.replay)]
        images = [(str(d / "rgb.png"), f.rgb) for d, f in zip(list_frames(args.replay), frames)]
        intr = frames[0].intrinsics
    else:
        import zenoh

        from .. import keys
        from ..frames import decode_frame
        key = keys.camera_frame(args.cell, args.camera_id)
        with zenoh.open(_conf(args)) as s:
            for i in range(args.frames):
                for r in s.get(key, timeout=10.0):
                    if r.ok is None:
                        raise CameraInputError(f"{key}: {r.err.payload.to_bytes().decode(errors='replace')}")
                    f = decode_frame(r.ok.payload.to_bytes())
                    images.append((f"{key}#{i}", f.rgb))
                    intr = f.intrinsics
                    break
        if not images:
            raise CameraInputError(f"{key}: no camera answered within 10 s")
    cal = calibrate(images, intr, spec, T_wb, dist, args.camera_id)
    print(cal.summary())
    if cal.reprojection_rms_px > args.max_rms_px:
        print(f"error: reprojection rms {cal.reprojection_rms_px:.3f} px > --max-rms-px {args.max_rms_px:g}: "
              "no file written (check the intrinsics, the board options, focus)", file=sys.stderr)
        return 1
    out = args.out or f"calibration-{args.camera_id}.json"
    write_calibration(out, cal)
    print(f"wrote {out}: T_world_camera =")
    print(np.array2string(cal.T_world_camera, precision=5, suppress_small=True))
    return 0
