"""Service configuration from the environment (prefix FSG_), e.g. FSG_MODELS_DIR=/models.

Lists (FSG_ZENOH_CONNECT, FSG_ZENOH_LISTEN, FSG_MODELS) are JSON arrays or comma separated.
Sizes are bytes, times seconds.
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Literal

from fsg.ort_session import check_choice
from pydantic import Field, field_validator, model_validator
from pydantic_settings import BaseSettings, NoDecode, SettingsConfigDict

CsvList = Annotated[list[str], NoDecode]


def _split(v):
    if v is None:
        return []
    if isinstance(v, str):
        s = v.strip()
        if s.startswith("["):
            import json

            return [str(x) for x in json.loads(s)]
        return [p.strip() for p in s.split(",") if p.strip()]
    return list(v)


class Settings(BaseSettings):
    model_config = SettingsConfigDict(env_prefix="FSG_", extra="ignore")

    # Models: models/<name>.onnx + models/<name>.json; `models` empty = every card in the directory.
    models_dir: Path = Path("models")
    models: CsvList = Field(default_factory=list)
    default_model: str = "fsg"
    verify_sha256: bool = True  # refuse a model whose file hash differs from its card's onnx_sha256
    intra_op_threads: int = Field(default=0, ge=0)  # 0 = onnxruntime's default (all cores)
    warmup_runs: int = Field(default=2, ge=0)
    # Execution provider and precision (fsg.ort_session): auto = OpenVINO bf16 where the CPU has AMX /
    # AVX-512 bf16, the provider is installed and the card's bf16 parity held; else the CPU provider, fp32.
    provider: str = "auto"  # auto | cpu | openvino
    precision: str = "auto"  # auto | fp32 | bf16
    openvino_device: str = "CPU"  # OpenVINO device_type (CPU, GPU, NPU)
    # OpenVINO inference streams of a session: 1 keeps both cores on one request (measured with 2 workers:
    # 2 streams halve each request's threads, c1 p50 +50%, no clear throughput gain; README "Latency")
    openvino_streams: int = Field(default=1, ge=1)

    # Concurrency: `workers` requests are processed at once, `queue_size` more may wait.
    workers: int = Field(default=1, ge=1, le=64)
    queue_size: int = Field(default=16, ge=0)
    retry_after_s: int = Field(default=1, ge=1)

    # Limits on client input.
    max_upload_bytes: int = Field(default=16 * 1024 * 1024, gt=0)
    max_pixels: int = Field(default=4096 * 4096, gt=0)  # per image, read from the header before decoding
    max_camera_json_bytes: int = Field(default=64 * 1024, gt=0)
    max_streams: int = Field(default=64, ge=1)  # temporal-filter states kept (least recently used dropped)
    # total memory of the temporal-filter states (MiB); least recently used streams dropped beyond it
    stream_state_mb: float = Field(default=256.0, gt=0)
    # a request's whole body must arrive within this many seconds (else 408); only then does it take
    # a queue slot, so a slow upload never holds one
    body_timeout_s: float = Field(default=30.0, gt=0)
    # HTTP connections (fsg_inference.serving): an idle keep-alive connection is closed after
    # keep_alive_s; a request's head must arrive whole within header_timeout_s (else 408) and
    # max_header_bytes (else 431)
    keep_alive_s: float = Field(default=5.0, gt=0)
    header_timeout_s: float = Field(default=10.0, gt=0)
    max_header_bytes: int = Field(default=16 * 1024, ge=1024)
    # the HTTP/1.1 parser under that guard: auto (httptools where installed, else h11) | httptools | h11
    http_parser: Literal["auto", "httptools", "h11"] = "auto"
    # HTTPS: a PEM certificate (chain) and its key (`fsg security init` writes tls/service.pem, .key)
    tls_certfile: Path | None = None
    tls_keyfile: Path | None = None

    # API keys (fsg_inference.auth): when any is set, every route but /healthz, /readyz needs header
    # X-API-Key with the route's scope: read (grasp, models, docs), execute (execute=true), metrics.
    api_key: str | None = None  # one plain key with every scope
    api_keys: str | None = None  # JSON list of {"name", "sha256" (hex of the key), "scopes"}
    api_keys_file: Path | None = None  # the same JSON in a file (a Docker secret)
    open_docs: bool = False  # /docs, /redoc and /openapi.json without a key
    open_metrics: bool = False  # /metrics without a key

    # Zenoh (execute=true publishes a GraspPlan on fsg/<cell>/plans).
    execute_enabled: bool = True
    cell: str = "cell1"
    zenoh_mode: str = "peer"
    zenoh_connect: CsvList = Field(default_factory=list)
    zenoh_listen: CsvList = Field(default_factory=list)
    zenoh_multicast_scouting: bool = False
    # A Zenoh JSON5 config file (TLS, user/password authentication: fsg.zenoh_config); the explicit
    # settings above are applied over it.
    zenoh_config: Path | None = None
    # The queryable fsg/<cell>/grasp (fsg_inference.zenoh_grasp, fsg.grasp_query) on the same session,
    # and this replica's own key fsg/<cell>/inference/<replica_id>/grasp with a liveliness token.
    grasp_queryable: bool = True
    replica_id: str | None = Field(default=None, max_length=128, pattern=r"^[A-Za-z0-9_.\-]+$")  # default <host>-<pid>
    camera_timeout_s: float = Field(default=5.0, gt=0)  # a {"camera_id"} query's wait for the camera's frame

    log_json: bool = True
    log_level: str = "INFO"

    @field_validator("models", "zenoh_connect", "zenoh_listen", mode="before")
    @classmethod
    def _lists(cls, v):
        return _split(v)

    @field_validator("provider", "precision", mode="before")
    @classmethod
    def _lower(cls, v):
        return v.strip().lower() if isinstance(v, str) else v

    @model_validator(mode="after")
    def _keys(self):
        from .auth import load_keys

        load_keys(self)  # ValueError naming FSG_API_KEYS[...] / FSG_API_KEYS_FILE
        return self

    @model_validator(mode="after")
    def _tls(self):
        if (self.tls_certfile is None) != (self.tls_keyfile is None):
            raise ValueError("FSG_TLS_CERTFILE, FSG_TLS_KEYFILE: give both or neither")
        for name in ("tls_certfile", "tls_keyfile"):
            f = getattr(self, name)
            if f is not None and not f.is_file():
                raise ValueError(f"FSG_{name.upper()}: {f} is not a file")
        return self

    @model_validator(mode="after")
    def _runtime(self):
        try:
            check_choice(self.provider, self.precision)
        except ValueError as exc:  # "provider: ..." -> "FSG_PROVIDER: ..."
            key, _, msg = str(exc).partition(": ")
            raise ValueError(f"FSG_{key.upper()}: {msg}") from None
        return self


def settings_error(exc) -> str:
    """One line per error of a pydantic ValidationError of Settings, each naming its FSG_ variable."""
    out = []
    for e in exc.errors():
        msg = str(e.get("msg", "invalid value")).removeprefix("Value error, ")
        loc = [str(p) for p in e.get("loc", ())]
        out.append(f"FSG_{loc[0].upper()}: {msg}" if loc else msg)
    return "; ".join(out)
