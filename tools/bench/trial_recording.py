"""`fsg bench grasp --record DIR`: every closed-loop trial as its own recording (fsg.recording,
MCAP, the recorder of `fsg record` and the operator's page), so a failed trial can be replayed and
looked at (Foxglove, or fsg.recording.read_recording).

    DIR/<method>/trial<NNN>-<object>.mcap   one trial (method: its key, e.g. fsg, ggcnn2-depth)
    DIR/index.json                          {"trials": [{method, key, trial, object, family, success,
                                            reason, file}, ...]}, rewritten after each trial

A trial's recording holds the frame the service was sent (the camera as the cell knows it:
intrinsics px, recorded T_world_camera, table plane), the service's answer with its grasps, the
plan and every status event of its job as they came over Zenoh (fsg_tools.record.CellTap on the
executor client's session), the executor's state after the job, and a metadata record "trial"
(method, object, family, seed, success, reason, final state).
"""

from __future__ import annotations

import contextlib
import json
import re
import threading
from pathlib import Path

import numpy as np


class _FinalAware:
    """The Recorder as CellTap writes to it, noting which jobs' final status event has been written."""

    def __init__(self, rec):
        self.rec = rec
        self.finals: set[str] = set()
        self._cv = threading.Condition()

    def __getattr__(self, name):
        return getattr(self.rec, name)

    def status(self, ev, log_ns=None) -> None:
        self.rec.status(ev, log_ns)
        if ev.final:
            with self._cv:
                self.finals.add(ev.job_id)
                self._cv.notify_all()

    def wait_final(self, job_id: str, timeout: float) -> bool:
        with self._cv:
            return self._cv.wait_for(lambda: job_id in self.finals, timeout)


class TrialRecording:
    """The recording of one trial (module docstring); `run_trial` feeds it."""

    def __init__(self, path: Path, cell):
        from fsg.recording import Recorder

        self.path = path
        self.rec = _FinalAware(Recorder(path, library="fsg bench grasp"))
        self._tap = None
        client = getattr(getattr(cell, "executor", None), "client", None)
        if client is not None:  # plans and status events as they travel over Zenoh
            from ..record import CellTap

            self._tap = CellTap(client.session, client.cell, self.rec, "sim")

    def frame(self, frame, camera, plane) -> int:
        """The trial's frame (fsg.sim SimFrame) with the camera and plane sent to the service; its seq."""
        from fsg.frames import RGBDFrame

        return self.rec.frame(RGBDFrame(frame.rgb, np.asarray(frame.depth, np.float32), camera.intrinsics,
                                        camera.T_world_camera, tuple(plane.coefficients) if plane else None,
                                        camera_id="sim"))

    def answer(self, answer: dict, frame_seq: int) -> None:
        self.rec.answer(answer, frame_seq)

    def job_done(self, job_id: str, timeout: float = 5.0) -> None:
        """After the job's final event reached the caller: until the tap has written it too, then
        the executor's state."""
        if self._tap is not None:
            self.rec.wait_final(job_id, timeout)
            self._tap.poll(frames=False)

    def outcome(self, record: dict, method_key: str, seed) -> None:
        self.rec.metadata("trial", {"method": record["method"], "key": method_key, "trial": record["trial"],
                                    "object": record["object"], "family": record["family"], "seed": list(seed),
                                    "success": bool(record["success"]), "reason": record.get("reason") or "",
                                    "final_state": record.get("final_state") or ""})

    def close(self) -> None:
        if self._tap is not None:
            self._tap.close()
        self.rec.close()


class TrialRecorder:
    """`--record DIR` of one benchmark run: a TrialRecording per trial and the index."""

    def __init__(self, root: str | Path):
        self.root = Path(root)
        self.root.mkdir(parents=True, exist_ok=True)
        self.index: list[dict] = []

    @contextlib.contextmanager
    def trial(self, cell, method_key: str, trial):
        """The recording of `trial` (fsg_tools.bench.trials.Trial) of `method_key`, closed on exit."""
        name = re.sub(r"[^A-Za-z0-9_.\-]", "_", trial.shape_id)
        path = self.root / method_key / f"trial{trial.index:03d}-{name}.mcap"
        tr = TrialRecording(path, cell)
        try:
            yield tr
        finally:
            tr.close()

    def add(self, record: dict, method_key: str, path: Path) -> None:
        self.index.append({"method": record["method"], "key": method_key, "trial": record["trial"],
                           "object": record["object"], "family": record["family"],
                           "success": bool(record["success"]), "reason": record.get("reason") or "",
                           "file": str(path.relative_to(self.root))})
        (self.root / "index.json").write_text(json.dumps({"trials": self.index}, indent=1) + "\n")
