"""API keys with scopes (fsg_inference.auth, issue 16): read / execute / metrics, the docs and
/metrics behind a key unless opened, the probes open, /readyz without internal messages for a
caller without a key, keys hashed at rest (inline JSON or a file)."""

from __future__ import annotations

import json

import httpx
import pytest
from fsg_inference.auth import Auth, key_hash, main, parse_keys
from fsg_inference.settings import Settings, settings_error
from pydantic import ValidationError

from .helpers import files_for

READ, EXEC, METRICS = "read-key-1", "exec-key-2", "metrics-key-3"
KEYS = json.dumps([{"name": "reader", "sha256": key_hash(READ), "scopes": ["read"]},
                   {"name": "operator", "sha256": key_hash(EXEC), "scopes": ["execute"]},
                   {"name": "prom", "sha256": key_hash(METRICS), "scopes": ["metrics"]}])


@pytest.fixture(scope="module")
def keyed(make_server):
    srv = make_server(api_keys=KEYS, models=["ggcnn2-depth"], default_model="ggcnn2-depth")
    yield srv
    srv.stop()


def get(srv, path, key=None, **kw):
    return httpx.get(srv.url + path, headers={"X-API-Key": key} if key else {}, timeout=30, **kw)


def test_each_route_needs_its_scope(keyed):
    for path in ("/v1/models", "/openapi.json", "/docs", "/metrics"):
        r = get(keyed, path)
        assert r.status_code == 401 and r.json()["error"]["field"] == "X-API-Key", path
        assert r.headers["www-authenticate"] == "ApiKey"
    assert get(keyed, "/v1/models", READ).status_code == 200
    assert get(keyed, "/v1/models", EXEC).status_code == 200  # execute implies read
    assert get(keyed, "/openapi.json", READ).status_code == 200
    r = get(keyed, "/metrics", READ)
    assert r.status_code == 403 and "'metrics' scope" in r.json()["error"]["message"]
    assert get(keyed, "/metrics", METRICS).status_code == 200
    assert get(keyed, "/v1/models", METRICS).status_code == 403
    assert get(keyed, "/v1/models", "wrong").status_code == 401
    assert get(keyed, "/healthz").status_code == 200  # probes stay open


def test_execute_true_needs_the_execute_scope(keyed, scene):
    files = files_for(scene["rgb_png"], scene["depth_png"], scene["camera"])
    r = httpx.post(keyed.url + "/grasp", files=files, headers={"X-API-Key": READ}, timeout=30)
    assert r.status_code == 200, r.text  # read may grasp
    for value in ("true", "1", "on", "YES"):
        r = httpx.post(keyed.url + "/grasp", params={"execute": value}, files=files, headers={"X-API-Key": READ},
                       timeout=30)
        assert r.status_code == 403, value
        e = r.json()["error"]
        assert e["field"] == "execute" and "'execute' scope" in e["message"]
    r = httpx.post(keyed.url + "/grasp", params={"execute": "true"}, files=files, headers={"X-API-Key": EXEC},
                   timeout=30)
    assert r.status_code == 422 and r.json()["error"]["code"] == "execute_disabled"  # past the key check


def test_readyz_hides_internal_messages_without_a_key(keyed):
    st = keyed.app.state.fsg
    st.registry.errors["broken"] = "onnxruntime: /secret/path/model.onnx failed"
    try:
        anon = get(keyed, "/readyz").json()
        assert anon["model_errors"] == {"broken": "error"}
        assert "/secret" not in json.dumps(anon)
        assert get(keyed, "/readyz", READ).json()["model_errors"]["broken"].startswith("onnxruntime")
    finally:
        del st.registry.errors["broken"]


def test_docs_and_metrics_can_be_opened():
    a = Auth(Settings(api_keys=KEYS, open_docs=True, open_metrics=True))
    assert a.required_scope("/openapi.json", b"") is None and a.required_scope("/metrics", b"") is None
    assert a.required_scope("/grasp", b"execute=false") == "read"
    assert a.required_scope("/v1/grasp", b"top_k=2&execute=t") == "execute"
    assert Auth(Settings()).check("/grasp", b"execute=true", {}) is None  # no keys: open, as before


def test_keys_from_a_file_and_bad_entries_named(tmp_path):
    f = tmp_path / "keys.json"
    f.write_text(KEYS)
    a = Auth(Settings(api_keys_file=f))
    assert a.principal({b"x-api-key": EXEC.encode()}).name == "operator"
    with pytest.raises(ValidationError) as e:
        Settings(api_keys='[{"sha256": "abc", "scopes": ["read"]}]')
    assert "FSG_API_KEYS[0].sha256" in settings_error(e.value)
    with pytest.raises(ValueError, match=r"FSG_API_KEYS\[0\].scopes"):
        parse_keys(json.dumps([{"sha256": key_hash("k"), "scopes": ["admin"]}]))
    with pytest.raises(ValidationError) as e:
        Settings(api_keys_file=tmp_path / "missing.json")
    assert "FSG_API_KEYS_FILE" in settings_error(e.value)


def test_new_key_command(capsys):
    assert main(["new", "read", "execute"]) == 0
    key, entry = capsys.readouterr().out.splitlines()
    e = json.loads(entry)
    assert e["sha256"] == key_hash(key) and e["scopes"] == ["read", "execute"] and key not in entry
    assert main(["new", "root"]) == 2
