"""Versioned pydantic v2 models of every HTTP and Zenoh message.

HTTP (inference service): `CameraInfo` is the multipart `camera` JSON; `GraspResponse` the answer
of POST /grasp; `ErrorResponse` every error. Zenoh (JSON payloads, UTF-8): `GraspPlan` on
`fsg/<cell>/plans`, `StatusEvent` on `fsg/<cell>/status/<job_id>`, `ControlCommand` on
`fsg/<cell>/control`, `ExecutorState` from the state queryable; RGB-D frames use the binary
layout of `fsg.frames`. Every message carries `schema_version`; receivers reject other major
versions. Units: metres, radians, pixels of the full uploaded image; world frame z up.
"""

from __future__ import annotations

import math
import time
import uuid
from enum import Enum
from typing import Annotated, Literal

from pydantic import BaseModel, ConfigDict, Field, field_validator, model_validator

from . import SCHEMA_VERSION

FiniteFloat = Annotated[float, Field(allow_inf_nan=False)]
PositiveFloat = Annotated[float, Field(gt=0, allow_inf_nan=False)]
Id = Annotated[str, Field(min_length=1, max_length=128, pattern=r"^[A-Za-z0-9_.\-]+$")]


class Message(BaseModel):
    """Base of all messages: strict about unknown versions, tolerant of added fields."""

    model_config = ConfigDict(extra="ignore", frozen=False)

    schema_version: int = SCHEMA_VERSION

    @field_validator("schema_version")
    @classmethod
    def _version(cls, v: int) -> int:
        if v != SCHEMA_VERSION:
            raise ValueError(f"unsupported schema_version {v}; this node speaks {SCHEMA_VERSION}")
        return v


def _check_rigid_rows(m: list[list[float]]) -> list[list[float]]:
    from .geometry import GeometryError, check_rigid

    try:
        check_rigid(m)
    except GeometryError as exc:
        raise ValueError(str(exc)) from None
    return m


# ----------------------------------------------------------------------------- HTTP


class CameraInfo(Message):
    """The `camera` multipart field: intrinsics (px), depth scale (m per uint16 unit),
    optional camera-to-world 4x4 (row-major, p_world = T p_camera) and table plane
    (a, b, c, d in the camera frame, a x + b y + c z + d = 0); depth_filtered: the depth was
    already filtered on the device (RealSense post-processing), so the service applies neither its
    spatial nor its temporal filter (`stream`) to it."""

    fx: PositiveFloat
    fy: PositiveFloat
    cx: FiniteFloat
    cy: FiniteFloat
    depth_scale: PositiveFloat = 0.001
    T_world_camera: list[list[FiniteFloat]] | None = None
    table_plane: list[FiniteFloat] | None = None
    depth_filtered: bool = False

    @field_validator("T_world_camera")
    @classmethod
    def _rigid(cls, v):
        if v is None:
            return v
        if len(v) != 4 or any(len(r) != 4 for r in v):
            raise ValueError("T_world_camera must be a 4x4 row-major matrix")
        return _check_rigid_rows(v)

    @field_validator("table_plane")
    @classmethod
    def _plane(cls, v):
        if v is None:
            return v
        if len(v) != 4:
            raise ValueError("table_plane must be [a, b, c, d]")
        if math.hypot(v[0], v[1], v[2]) < 1e-9:  # hypot: no overflow for huge coefficients
            raise ValueError("table_plane normal (a, b, c) must be non-zero")
        return v


class ModelIdentity(BaseModel):
    name: str
    version: str
    sha256: str


class Timings(BaseModel):
    """Per-stage wall times of one request, milliseconds."""

    decode: float
    preprocess: float
    inference: float
    postprocess: float
    total: float


class PixelPose(BaseModel):
    """Grasp in the uploaded image: centre (px), angle (rad, (-pi/2, pi/2]), opening (px)."""

    x: float
    y: float
    angle_rad: float
    width_px: float


class Heights(BaseModel):
    """h* (network) and h_m (depth reading) above the table, metres; measured is null when missing;
    sigma_m: the network's standard deviation of h* (m), null for a model without one;
    fused_m: the best single estimate (fsg.height_fusion: h_m where it agrees with h* within
    max(10 mm, 1 sigma), else h*), null when h* is."""

    predicted_m: float | None
    measured_m: float | None
    sigma_m: float | None = None
    fused_m: float | None = None


class PrimitiveOut(BaseModel):
    """Suggested primitive of the default hand: id 1 flat/small, 2 normal; fingertip closing height (m)."""

    id: int
    name: str
    close_height_m: float
    reason: str | None = None


class WorldPose(BaseModel):
    """Grasp centre in the world frame (m, z up), yaw about z (rad), opening (m)."""

    x: float
    y: float
    z: float
    yaw_rad: float
    width_m: float


class GraspOut(BaseModel):
    rank: int
    quality: float
    pixel: PixelPose
    height: Heights
    primitive: PrimitiveOut
    world: WorldPose | None = None


class GraspResponse(Message):
    request_id: str
    model: ModelIdentity
    table_depth_m: float | None
    timings_ms: Timings
    grasps: list[GraspOut]
    job_id: str | None = None
    overlay_png_base64: str | None = None
    roi: dict | None = None  # the 300 x 300 crop used: {"x0", "y0", "size"} in image pixels


class ErrorBody(BaseModel):
    code: str
    message: str
    field: str | None = None


class ErrorResponse(BaseModel):
    error: ErrorBody


# ----------------------------------------------------------------------------- Zenoh


def new_job_id() -> str:
    return uuid.uuid4().hex


class PlanGrasp(BaseModel):
    """The grasp to execute, world frame: centre x, y (m), z = depth-derived surface height (m),
    yaw about z (rad), opening width (m), quality 0..1."""

    x: FiniteFloat
    y: FiniteFloat
    z: FiniteFloat
    yaw_rad: FiniteFloat
    width_m: PositiveFloat
    quality: FiniteFloat = 1.0


class PlanHeights(BaseModel):
    """h* and h_m above the table plane (m); measured_m null when the depth reading was missing;
    sigma_m: standard deviation of h* (m, >= 0); null: the primitive choice ignores uncertainty."""

    predicted_m: FiniteFloat
    measured_m: FiniteFloat | None = None
    sigma_m: Annotated[float, Field(ge=0, allow_inf_nan=False)] | None = None


class FrameInfo(BaseModel):
    """Where the grasp came from: the frame its pose is expressed in and the table height there."""

    frame_id: Literal["world"] = "world"
    table_z_m: FiniteFloat = 0.0
    camera_id: str | None = None
    T_world_camera: list[list[FiniteFloat]] | None = None

    @field_validator("T_world_camera")
    @classmethod
    def _rigid(cls, v):
        return v if v is None else _check_rigid_rows(v)


class GraspPlan(Message):
    """A grasp plan on `fsg/<cell>/plans`. `z_rule` selects the primitive's z2 rule
    (fsg.primitives.Z2_RULES); `use_primitives` false means plain GG-CNN execution (close at
    the depth-derived height, as the baselines of the paper do)."""

    job_id: Id
    cell: Id = "cell1"
    created_at: float = Field(default_factory=time.time)
    grasp: PlanGrasp
    heights: PlanHeights
    frame: FrameInfo
    use_primitives: bool = True
    z_rule: Literal["paper", "predicted", "measured", "consistent", "fused"] = "paper"
    source: str | None = None  # e.g. model name
    request_id: str | None = None


class JobState(str, Enum):
    ACCEPTED = "accepted"
    MOVING = "moving"
    APPROACHING = "approaching"
    CLOSING = "closing"
    LIFTING = "lifting"
    PLACING = "placing"
    SUCCEEDED = "succeeded"
    FAILED = "failed"
    CANCELLED = "cancelled"

    @property
    def is_final(self) -> bool:
        return self in FINAL_STATES


FINAL_STATES = frozenset({JobState.SUCCEEDED, JobState.FAILED, JobState.CANCELLED})
# Order of the non-final states of a normal run (a job may end in a final state at any point).
PROGRESS_ORDER = (JobState.ACCEPTED, JobState.MOVING, JobState.APPROACHING, JobState.CLOSING,
                  JobState.LIFTING, JobState.PLACING)


class StatusEvent(Message):
    """One status event of a job on `fsg/<cell>/status/<job_id>`; seq starts at 0 and increases
    by 1 per event of the job; exactly one event per job is final."""

    job_id: Id
    seq: int = Field(ge=0)
    state: JobState
    stamp: float = Field(default_factory=time.time)
    executor_id: str | None = None
    reason: str | None = None
    primitive: PrimitiveOut | None = None
    detail: dict = Field(default_factory=dict)

    @property
    def final(self) -> bool:
        return self.state.is_final

    @model_validator(mode="after")
    def _reason_on_failure(self):
        if self.state == JobState.FAILED and not self.reason:
            raise ValueError("a failed status must carry a reason")
        return self


class ControlCommand(Message):
    """On `fsg/<cell>/control`: cancel one job (job_id) or stop the executor's current motion
    and clear its queue (job_id null)."""

    command: Literal["cancel", "stop"]
    job_id: Id | None = None
    reason: str | None = None

    @model_validator(mode="after")
    def _job_for_cancel(self):
        if self.command == "cancel" and not self.job_id:
            raise ValueError("cancel needs a job_id")
        return self


class ExecutorState(Message):
    """Reply of the state queryable `fsg/<cell>/executor/<id>/state`."""

    executor_id: str
    adapter: str
    state: Literal["idle", "busy", "stopping", "error"]
    current_job: str | None = None
    queue_length: int = 0
    queue_capacity: int = 0
    last_job: str | None = None
    last_state: JobState | None = None
    safety: str = "normal"
    objects_on_table: int | None = None  # simulation only: objects left in the drop area


def dumps(msg: BaseModel) -> bytes:
    """Serialise a message to its UTF-8 JSON payload."""
    return msg.model_dump_json().encode("utf-8")


def loads(cls: type[BaseModel], payload: bytes | str):
    """Parse a JSON payload into `cls` (raises pydantic.ValidationError on bad input)."""
    return cls.model_validate_json(payload)
