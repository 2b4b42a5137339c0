"""API keys with scopes: who may call which route of the service.

Scopes: `read` (POST /grasp without execute, /v1/models, the docs and /openapi.json unless
`FSG_OPEN_DOCS`), `execute` (POST /grasp?execute=true: moves the arm; implies `read`), `metrics`
(/metrics unless `FSG_OPEN_METRICS`). /healthz and /readyz never need a key (probes); /readyz
then reports states without the internal error messages.

Keys are kept hashed (sha256 hex of the key): `FSG_API_KEYS` is a JSON list of
`{"name": ..., "sha256": ..., "scopes": [...]}`, `FSG_API_KEYS_FILE` a file of the same JSON (a
Docker secret); `FSG_API_KEY` (one plain key) keeps working and holds every scope. With none of
them set every route is open, as before. `python -m fsg_inference.auth new read execute` prints a
fresh key and its entry.
"""

from __future__ import annotations

import hashlib
import hmac
import json
import secrets
import sys
from dataclasses import dataclass
from pathlib import Path
from urllib.parse import parse_qsl

from .errors import ApiError

SCOPES = ("read", "execute", "metrics")
HEALTH_PATHS = {"/healthz", "/readyz"}
DOC_PATHS = {"/openapi.json", "/docs", "/docs/oauth2-redirect", "/redoc"}
GRASP_PATHS = {"/grasp", "/v1/grasp"}
_TRUE = {"1", "true", "t", "yes", "y", "on"}  # what FastAPI reads as a true bool query value


def key_hash(key: str) -> str:
    return hashlib.sha256(key.encode()).hexdigest()


@dataclass(frozen=True)
class ApiKey:
    name: str
    sha256: str
    scopes: frozenset[str]


def parse_keys(text: str, origin: str = "FSG_API_KEYS") -> list[ApiKey]:
    """The key entries of a JSON list; ValueError naming `origin` and the entry when one is wrong."""
    try:
        raw = json.loads(text)
    except json.JSONDecodeError as exc:
        raise ValueError(f"{origin}: not JSON ({exc.msg})") from None
    if not isinstance(raw, list):
        raise ValueError(f"{origin}: a JSON list of {{name, sha256, scopes}} expected")
    out = []
    for i, e in enumerate(raw):
        if not isinstance(e, dict):
            raise ValueError(f"{origin}[{i}]: an object {{name, sha256, scopes}} expected")
        h, scopes = str(e.get("sha256", "")).lower(), e.get("scopes")
        if len(h) != 64 or any(c not in "0123456789abcdef" for c in h):
            raise ValueError(f"{origin}[{i}].sha256: the sha256 hex digest (64 characters) of the key expected")
        if not isinstance(scopes, list) or not scopes or any(s not in SCOPES for s in scopes):
            raise ValueError(f"{origin}[{i}].scopes: a non-empty list of {', '.join(SCOPES)} expected")
        s = frozenset(scopes) | ({"read"} if "execute" in scopes else set())
        out.append(ApiKey(str(e.get("name") or f"key{i}"), h, s))
    return out


def load_keys(settings) -> list[ApiKey]:
    """Every key the settings name (FSG_API_KEY, FSG_API_KEYS, FSG_API_KEYS_FILE)."""
    keys = []
    if settings.api_key:
        keys.append(ApiKey("api_key", key_hash(settings.api_key), frozenset(SCOPES)))
    if settings.api_keys:
        keys += parse_keys(settings.api_keys)
    if settings.api_keys_file:
        try:
            text = Path(settings.api_keys_file).read_text()
        except OSError as exc:
            raise ValueError(f"FSG_API_KEYS_FILE: cannot read {settings.api_keys_file}: {exc.strerror}") from None
        keys += parse_keys(text, "FSG_API_KEYS_FILE")
    return keys


class Auth:
    """The service's key table and route policy; `check` is called by the middleware per request."""

    def __init__(self, settings):
        self.keys = load_keys(settings)
        self.open_docs = settings.open_docs
        self.open_metrics = settings.open_metrics

    @property
    def enabled(self) -> bool:
        return bool(self.keys)

    def principal(self, headers: dict) -> ApiKey | None:
        """The key of the X-API-Key header, or None (compared in constant time per entry)."""
        given = headers.get(b"x-api-key", b"")
        if not given:
            return None
        h = hashlib.sha256(given).hexdigest().encode()
        found = None
        for k in self.keys:
            if hmac.compare_digest(h, k.sha256.encode()):
                found = k
        return found

    def required_scope(self, path: str, query_string: bytes, always_open: bool = False) -> str | None:
        """The scope a request needs (None: open). `always_open`: the caller's open paths (static
        assets); health, metrics and docs are decided here first."""
        if path in HEALTH_PATHS:
            return None
        if path == "/metrics":
            return None if self.open_metrics else "metrics"
        if path in DOC_PATHS:
            return None if self.open_docs else "read"
        if always_open:
            return None
        if path in GRASP_PATHS:
            q = parse_qsl(query_string.decode("latin-1"), keep_blank_values=True)
            if any(k == "execute" and v.strip().lower() in _TRUE for k, v in q):
                return "execute"
        return "read"

    def check(self, path: str, query_string: bytes, headers: dict, always_open: bool = False) -> ApiError | None:
        """None when the request may go on, else the 401 (no / wrong key) or 403 (scope) error."""
        if not self.keys:
            return None
        need = self.required_scope(path, query_string, always_open)
        if need is None:
            return None
        k = self.principal(headers)
        if k is None:
            return ApiError(401, "unauthorized", "missing or wrong API key (header X-API-Key)", "X-API-Key",
                            {"WWW-Authenticate": "ApiKey"})
        if need not in k.scopes:
            field = "execute" if need == "execute" else "X-API-Key"
            return ApiError(403, "forbidden", f"{field}: the API key {k.name!r} lacks the {need!r} scope", field)
        return None


def new_entry(name: str, scopes: list[str]) -> tuple[str, dict]:
    """A fresh random key and its FSG_API_KEYS entry (only the hash is kept)."""
    key = secrets.token_urlsafe(32)
    return key, {"name": name, "sha256": key_hash(key), "scopes": scopes}


def main(argv: list[str] | None = None) -> int:
    """`python -m fsg_inference.auth new SCOPE...`: a key (stdout line 1) and its entry (line 2)."""
    argv = sys.argv[1:] if argv is None else argv
    if len(argv) < 2 or argv[0] != "new" or any(s not in SCOPES for s in argv[1:]):
        print(f"usage: python -m fsg_inference.auth new SCOPE... (scopes: {', '.join(SCOPES)})", file=sys.stderr)
        return 2
    key, entry = new_entry("-".join(argv[1:]), argv[1:])
    print(key)
    print(json.dumps(entry))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
