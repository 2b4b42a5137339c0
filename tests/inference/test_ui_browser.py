"""The operator's page and the offline docs in headless Chromium (Debian's `chromium`, driven by
Playwright's Python client; `.ci/run` installs both), against a real cell on loopback: the
executor worker (PyBullet UR5 + soft gripper, SimAdapter, its camera queryable) and the service
with the shipped models, every Zenoh peer on a free port with multicast scouting off.

The page at 1024 x 768 shows the camera frame, a capture & plan draws the ranked grasps, an
execute shows the job's status events arriving, STOP reaches the executor and the job ends with its
final event; its screenshot is docs/ui.png (README "The operator's view"; FSG_UPDATE_DOCS=1 rewrites it). /docs, with
every request off the service's origin blocked, renders its operations."""

from __future__ import annotations

import os
import shutil
from pathlib import Path

import pytest
from fsg.net import free_port

from .helpers import REPO, SHIPPED

CHROMIUM = os.environ.get("FSG_CHROMIUM", "/usr/bin/chromium")
ARGS = ["--no-sandbox", "--headless", "--disable-gpu", "--disable-background-networking",
        "--disable-component-update", "--disable-sync", "--no-first-run", "--disable-quic"]
KEY = "browser-test-key"

pytestmark = [
    pytest.mark.skipif(not (os.path.exists(CHROMIUM) or shutil.which("chromium")),
                       reason="no Chromium here (apt-get install chromium; .ci/run installs it)"),
    pytest.mark.timeout(600),
]


@pytest.fixture(scope="module")
def browser():
    sync_api = pytest.importorskip("playwright.sync_api", reason="playwright is not installed (pip install playwright)")
    exe = CHROMIUM if os.path.exists(CHROMIUM) else shutil.which("chromium")
    with sync_api.sync_playwright() as pw:
        b = pw.chromium.launch(executable_path=exe, args=ARGS)
        yield b
        b.close()


@pytest.fixture(scope="module")
def sim_cell(tmp_path_factory, make_server):
    """A real simulated cell: the worker on its own loopback port, two objects dropped, and the
    service (shipped models, execute on) connected to it."""
    pytest.importorskip("pybullet")
    from fsg.sim.scene import SimWorld
    from fsg_executor.adapters.sim import SimAdapter
    from fsg_executor.client import ExecutorClient
    from fsg_executor.config import ExecutorConfig, ZenohSettings
    from fsg_executor.worker import Worker

    endpoint = f"tcp/127.0.0.1:{free_port()}"
    world = SimWorld(seed=0, sensor="fuzzy")
    adapter = SimAdapter(world)
    cfg = ExecutorConfig(cell="uisim", executor_id="sim-ex", zenoh=ZenohSettings(listen=[endpoint]),
                         journal_path=tmp_path_factory.mktemp("journal") / "journal.sqlite")
    worker = Worker(cfg, adapter).start()
    client = ExecutorClient("uisim", connect=[endpoint])
    try:
        client.wait_for_executor("sim-ex", timeout=30)
        client.reset_scene("sim-ex", ["box", "bottle"], seed=0)
        srv = make_server(models_dir=SHIPPED, models=["fsg"], execute_enabled=True, cell="uisim",
                          zenoh_connect=[endpoint], api_key=KEY)
        srv.client = client
        yield srv
        srv.stop()
    finally:
        client.close()
        worker.stop()
        world.close()


def _page(browser, url: str, key: str | None = None):
    ctx = browser.new_context(viewport={"width": 1024, "height": 768})
    if key:
        ctx.add_init_script(f"sessionStorage.setItem('fsg-api-key', {key!r});")
    page = ctx.new_page()
    page.on("dialog", lambda d: d.accept())  # the execute / stop confirmations
    errors: list[str] = []
    page.on("pageerror", lambda e: errors.append(str(e)))
    page.goto(url)
    return ctx, page, errors


def _screenshot_path(tmp_path) -> Path:
    """docs/ui.png with FSG_UPDATE_DOCS=1 (README's picture), else under the test's tmp_path, so a
    test run leaves the checkout as it was."""
    return REPO / "docs" / "ui.png" if os.environ.get("FSG_UPDATE_DOCS") == "1" else tmp_path / "ui.png"


def test_the_page_shows_the_frame_the_grasps_the_job_and_stops_it(browser, sim_cell, tmp_path):
    srv = sim_cell
    ctx, page, errors = _page(browser, srv.url + "/ui", KEY)
    try:
        page.wait_for_function("document.getElementById('frame').naturalWidth > 0", timeout=60_000)
        assert page.eval_on_selector("#frame", "e => [e.naturalWidth, e.naturalHeight]") == [640, 480]
        page.wait_for_function("document.getElementById('exec-state').textContent.includes('idle')", timeout=60_000)
        page.click("#btn-plan")
        page.wait_for_selector("#grasps tbody tr.top", timeout=60_000)
        rows = page.eval_on_selector_all("#grasps tbody tr", "rs => rs.map(r => r.children[0].textContent)")
        assert rows[0] == "1" and len(rows) >= 1
        # the grasps are drawn on the frame: green (rank 1) pixels on the overlay canvas, once the
        # planned frame's image has arrived (the table is filled first; a loaded machine took longer)
        green_js = """() => { const c = document.getElementById('overlay');
            const d = c.getContext('2d').getImageData(0, 0, c.width, c.height).data; let n = 0;
            for (let i = 0; i < d.length; i += 4) if (d[i + 1] > 200 && d[i] < 50 && d[i + 3] > 0) n++;
            return n; }"""
        page.wait_for_function(f"({green_js})() > 20", timeout=60_000)
        assert page.evaluate(green_js) > 20

        assert not page.is_disabled("#btn-execute")
        page.click("#btn-execute")
        page.wait_for_function("document.querySelectorAll('#events li').length >= 2", timeout=60_000)
        page.click("#btn-stop")
        page.wait_for_selector("#events li.final", timeout=120_000)
        final = page.text_content("#job-result")
        job = page.text_content("#job-id")
        states = page.eval_on_selector_all("#events li", "ls => ls.map(l => l.className.split(' ')[0])")
        assert states[0] == "accepted" and states[-1] in ("cancelled", "failed", "succeeded")
        last = srv.client.last_status(job, timeout=5)
        assert last is not None and last.final and last.state.value == states[-1]
        assert final.startswith(states[-1])
        print("job states:", states, "result:", final)
        page.screenshot(path=str(_screenshot_path(tmp_path)))
        assert not errors, errors
    finally:
        ctx.close()


def test_docs_render_offline(browser, server):
    ctx = browser.new_context(viewport={"width": 1024, "height": 768})
    page = ctx.new_page()
    blocked: list[str] = []

    def route(r):
        if r.request.url.startswith(server.url):
            return r.continue_()
        blocked.append((r.request.resource_type, r.request.url))
        return r.abort()

    page.route("**/*", route)
    try:
        page.goto(server.url + "/docs")
        page.wait_for_selector(".opblock-summary-path", timeout=30_000)
        paths = page.eval_on_selector_all(".opblock-summary-path", "es => es.map(e => e.textContent)")
        assert "/grasp" in paths and "/healthz" in paths
        page.goto(server.url + "/redoc")
        page.wait_for_function("document.body.innerText.includes('ranked grasps of one RGB-D frame')",
                               timeout=30_000)
        # nothing the pages need comes from off the service: ReDoc's bundle only asks for its
        # "API docs by Redocly" footer logo (an <img> from cdn.redoc.ly, left blank offline)
        assert all(kind == "image" for kind, _ in blocked), blocked
    finally:
        ctx.close()
