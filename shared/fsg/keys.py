"""The Zenoh key space of a cell (README "A real robot, other cell software"). `cell` is the deployment
name (default cell1).

Key segments may not contain '/', wildcards ('*', '$*', '**'), '?' or '#'.
"""

from __future__ import annotations

import re

DEFAULT_CELL = "cell1"
_SEGMENT = re.compile(r"^[A-Za-z0-9_.\-]+$")


def _seg(value: str, what: str) -> str:
    if not isinstance(value, str) or not _SEGMENT.match(value):
        raise ValueError(f"{what} {value!r} is not a valid key segment (letters, digits, _ . - only)")
    return value


def plans(cell: str = DEFAULT_CELL) -> str:
    """Grasp plans (GraspPlan JSON), put by the service or cell software."""
    return f"fsg/{_seg(cell, 'cell')}/plans"


def status(cell: str, job_id: str) -> str:
    """Status events (StatusEvent JSON) of one job, ordered, the last one final."""
    return f"fsg/{_seg(cell, 'cell')}/status/{_seg(job_id, 'job_id')}"


def status_all(cell: str = DEFAULT_CELL) -> str:
    """Wildcard over the status of every job of the cell."""
    return f"fsg/{_seg(cell, 'cell')}/status/*"


def control(cell: str = DEFAULT_CELL) -> str:
    """Cancel / stop commands (ControlCommand JSON)."""
    return f"fsg/{_seg(cell, 'cell')}/control"


def executor_liveliness(cell: str, executor_id: str) -> str:
    """Liveliness token: the executor is up."""
    return f"fsg/{_seg(cell, 'cell')}/executor/{_seg(executor_id, 'executor_id')}"


def executor_liveliness_all(cell: str = DEFAULT_CELL) -> str:
    return f"fsg/{_seg(cell, 'cell')}/executor/*"


def executor_state(cell: str, executor_id: str) -> str:
    """Queryable: ExecutorState JSON."""
    return f"fsg/{_seg(cell, 'cell')}/executor/{_seg(executor_id, 'executor_id')}/state"


def camera_frame(cell: str, camera_id: str) -> str:
    """Queryable: one RGB-D frame in the binary layout of fsg.frames."""
    return f"fsg/{_seg(cell, 'cell')}/camera/{_seg(camera_id, 'camera_id')}/frame"


def job_id_from_status_key(key: str) -> str:
    """The job id of a `fsg/<cell>/status/<job_id>` key."""
    parts = str(key).split("/")
    if len(parts) != 4 or parts[0] != "fsg" or parts[2] != "status":
        raise ValueError(f"{key!r} is not a status key")
    return parts[3]
