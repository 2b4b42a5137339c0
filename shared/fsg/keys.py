"""The Zenoh key space of a cell (README "A real robot, other cell software"). `cell` is the deployment
name (default cell1).

Key segments may not contain '/', wildcards ('*', '$*', '**'), '?' or '#'.
"""

from __future__ import annotations

import re

DEFAULT_CELL = "cell1"
_SEGMENT = re.compile(r"^[A-Za-z0-9_.\-]+$")


def segment(value: str, what: str) -> str:
    """`value` if it can stand as one key segment (letters, digits, _ . -), else ValueError naming `what`."""
    if not isinstance(value, str) or not _SEGMENT.match(value):
        raise ValueError(f"{what} {value!r} is not a valid key segment (letters, digits, _ . - only)")
    return value


def plans(cell: str = DEFAULT_CELL) -> str:
    """Grasp plans (GraspPlan JSON), put by the service or cell software."""
    return f"fsg/{segment(cell, 'cell')}/plans"


def status(cell: str, job_id: str) -> str:
    """Status events (StatusEvent JSON) of one job, ordered, the last one final."""
    return f"fsg/{segment(cell, 'cell')}/status/{segment(job_id, 'job_id')}"


def status_all(cell: str = DEFAULT_CELL) -> str:
    """Wildcard over the status of every job of the cell."""
    return f"fsg/{segment(cell, 'cell')}/status/*"


def control(cell: str = DEFAULT_CELL) -> str:
    """Cancel / stop commands (ControlCommand JSON)."""
    return f"fsg/{segment(cell, 'cell')}/control"


def executor_liveliness(cell: str, executor_id: str) -> str:
    """Liveliness token: the executor is up."""
    return f"fsg/{segment(cell, 'cell')}/executor/{segment(executor_id, 'executor_id')}"


def executor_liveliness_all(cell: str = DEFAULT_CELL) -> str:
    return f"fsg/{segment(cell, 'cell')}/executor/*"


def executor_state(cell: str, executor_id: str) -> str:
    """Queryable: ExecutorState JSON."""
    return f"{executor_liveliness(cell, executor_id)}/state"


def executor_state_all(cell: str = DEFAULT_CELL) -> str:
    """Wildcard over the state queryables of every executor of the cell."""
    return f"{executor_liveliness_all(cell)}/state"


def sim_reset(cell: str, executor_id: str) -> str:
    """Queryable of a simulated executor: {"families": [...], "seed": n} clears the table, drops objects."""
    return f"{executor_liveliness(cell, executor_id)}/sim/reset"


def camera_frame(cell: str, camera_id: str) -> str:
    """Queryable: one RGB-D frame in the binary layout of fsg.frames."""
    return f"fsg/{segment(cell, 'cell')}/camera/{segment(camera_id, 'camera_id')}/frame"


def camera_frame_all(cell: str = DEFAULT_CELL) -> str:
    """Wildcard over the frame queryables of every camera of the cell."""
    return f"fsg/{segment(cell, 'cell')}/camera/*/frame"


def camera_liveliness(cell: str, camera_id: str) -> str:
    """Liveliness token of a camera node while its frames flow (fsg.camera.node)."""
    return f"fsg/{segment(cell, 'cell')}/camera/{segment(camera_id, 'camera_id')}"


def camera_liveliness_all(cell: str = DEFAULT_CELL) -> str:
    return f"fsg/{segment(cell, 'cell')}/camera/*"


def grasp(cell: str = DEFAULT_CELL) -> str:
    """Queryable of every inference replica of the cell (declared complete): ranked grasps, the JSON
    of POST /grasp, for a camera id or a frame (fsg.grasp_query). One replica answers a query."""
    return f"fsg/{segment(cell, 'cell')}/grasp"


def inference_liveliness(cell: str, replica_id: str) -> str:
    """Liveliness token of one inference replica (its Zenoh session is up and serving)."""
    return f"fsg/{segment(cell, 'cell')}/inference/{segment(replica_id, 'replica_id')}"


def inference_liveliness_all(cell: str = DEFAULT_CELL) -> str:
    return f"fsg/{segment(cell, 'cell')}/inference/*"


def inference_grasp(cell: str, replica_id: str) -> str:
    """Queryable of one replica only (the same answers as `grasp`): clients spread load with it."""
    return f"{inference_liveliness(cell, replica_id)}/grasp"


def replica_id_from_liveliness_key(key: str) -> str:
    """The replica id of a `fsg/<cell>/inference/<replica_id>` liveliness key."""
    parts = str(key).split("/")
    if len(parts) != 4 or parts[0] != "fsg" or parts[2] != "inference":
        raise ValueError(f"{key!r} is not an inference liveliness key")
    return parts[3]


def executor_id_from_liveliness_key(key: str) -> str:
    """The executor id of a `fsg/<cell>/executor/<executor_id>` liveliness key."""
    parts = str(key).split("/")
    if len(parts) != 4 or parts[0] != "fsg" or parts[2] != "executor":
        raise ValueError(f"{key!r} is not an executor liveliness key")
    return parts[3]


def job_id_from_status_key(key: str) -> str:
    """The job id of a `fsg/<cell>/status/<job_id>` key."""
    parts = str(key).split("/")
    if len(parts) != 4 or parts[0] != "fsg" or parts[2] != "status":
        raise ValueError(f"{key!r} is not a status key")
    return parts[3]
