// The operator's page (fsg_inference/routes/ui.py): plain JS, no framework, no CDN.
// Every /ui/api call carries the API key the operator typed (X-API-Key); the status events arrive
// as server-sent events read with fetch (EventSource cannot send a header).
"use strict";

const $ = (id) => document.getElementById(id);
const state = { kind: "rgb", frameSeq: -1, frame: null, answer: null, job: null, events: {}, streaming: false };

function apiKey() { return sessionStorage.getItem("fsg-api-key") || ""; }
$("apikey").value = apiKey();
$("apikey").addEventListener("change", (e) => { sessionStorage.setItem("fsg-api-key", e.target.value); startEvents(); });

async function api(path, opts = {}) {
  const headers = Object.assign({}, opts.headers || {});
  if (apiKey()) headers["X-API-Key"] = apiKey();
  if (opts.json !== undefined) { headers["Content-Type"] = "application/json"; opts.body = JSON.stringify(opts.json); }
  const r = await fetch(path, Object.assign({}, opts, { headers }));
  if (!r.ok) {
    let msg = r.status + "";
    try { const b = await r.json(); msg = (b.error && b.error.message) || JSON.stringify(b); } catch (_) { /* not JSON */ }
    throw new Error(msg);
  }
  return r;
}

function say(text, err = false) { const m = $("message"); m.textContent = text; m.className = err ? "err" : "muted"; }
const mm = (m) => (m === null || m === undefined ? "-" : (1000 * m).toFixed(0));

// ---------------------------------------------------------------- frame and grasps
async function refreshFrame(force = false) {
  try {
    const info = await (await api("/ui/api/frame")).json();
    if (!force && info.seq === state.frameSeq) return;
    await showFrame(info);
  } catch (e) { $("frame-info").textContent = "no frame: " + e.message; }
}

async function showFrame(info) {
  const r = await api(`/ui/api/frame/${state.kind}.png`);
  const blob = await r.blob();
  const img = $("frame");
  const old = img.src;
  img.src = URL.createObjectURL(blob);
  if (old) URL.revokeObjectURL(old);
  // the seq of the image itself (a newer frame may have arrived since `info`)
  state.frameSeq = Number(r.headers.get("X-Frame-Seq") || info.seq); state.frame = info;
  $("stage").style.aspectRatio = `${info.width} / ${info.height}`;
  const rng = info.depth_range_m ? ` · depth ${info.depth_range_m[0].toFixed(3)}-${info.depth_range_m[1].toFixed(3)} m` : "";
  $("frame-info").textContent = `frame ${info.seq} · ${info.camera_id || "camera"} · ${info.width}x${info.height}` +
    ` · ${new Date(info.stamp_ns / 1e6).toLocaleTimeString()}${rng}`;
  drawGrasps();
}

function drawGrasps() {
  const c = $("overlay"), f = state.frame;
  if (!f) return;
  c.width = f.width; c.height = f.height;
  const g = c.getContext("2d");
  g.clearRect(0, 0, c.width, c.height);
  const a = state.answer;
  if (!a) return;
  const older = a.frameSeq !== state.frameSeq;  // planned on an earlier frame: dashed
  const lw = Math.max(2, f.width / 320);
  for (const gr of a.grasps.slice().reverse()) {
    const p = gr.pixel, w = Math.max(p.width_px, 2), ang = p.angle_rad;
    const ux = Math.cos(ang), uy = -Math.sin(ang), vx = Math.sin(ang), vy = Math.cos(ang), j = Math.max(w / 4, 3);
    const top = gr.rank === 1;
    g.save();
    g.lineWidth = top ? 2 * lw : lw;
    g.strokeStyle = top ? "#00ff66" : "#ffb300";
    if (older) g.setLineDash([3 * lw, 3 * lw]);
    g.beginPath();  // the grasp rectangle: closing line w, jaws 2j
    const pts = [[-w / 2, -j], [w / 2, -j], [w / 2, j], [-w / 2, j]].map(([s, t]) => [p.x + ux * s + vx * t, p.y + uy * s + vy * t]);
    g.moveTo(pts[0][0], pts[0][1]); for (const q of pts.slice(1)) g.lineTo(q[0], q[1]); g.closePath(); g.stroke();
    g.fillStyle = g.strokeStyle;
    g.font = `bold ${Math.round(7 * lw)}px system-ui`;
    g.fillText(`${gr.rank} q${gr.quality.toFixed(2)}`, p.x + j + 4, p.y - j - 4);
    g.restore();
  }
}

function showAnswer(res) {
  const a = res.answer;
  state.answer = { grasps: a.grasps, frameSeq: res.frame.seq, job_id: a.job_id };
  const tb = $("grasps").querySelector("tbody");
  tb.innerHTML = "";
  if (!a.grasps.length) tb.innerHTML = '<tr><td colspan="5" class="muted">no grasp found</td></tr>';
  for (const g of a.grasps) {
    const tr = document.createElement("tr");
    if (g.rank === 1) tr.className = "top";
    for (const v of [g.rank, g.quality.toFixed(3), mm(g.height.predicted_m), mm(g.height.measured_m), g.primitive.name]) {
      const td = document.createElement("td"); td.textContent = v; tr.appendChild(td);
    }
    tb.appendChild(tr);
  }
  $("btn-execute").disabled = !a.grasps.length || !a.grasps[0].world;
}

// ---------------------------------------------------------------- controls
$("btn-plan").onclick = async () => {
  say("capturing and planning ...");
  try {
    const res = await (await api("/ui/api/plan", { method: "POST" })).json();
    showAnswer(res);
    await showFrame(res.frame);
    say(`${res.answer.grasps.length} grasps from ${res.answer.model.name} in ${res.ms} ms (no motion)`);
  } catch (e) { say("plan failed: " + e.message, true); }
};

$("btn-execute").onclick = async () => {
  const top = state.answer && state.answer.grasps[0];
  if (!top || !confirm(`Execute grasp 1 (quality ${top.quality.toFixed(2)}, ${top.primitive.name})? The arm will move.`)) return;
  try {
    const res = await (await api("/ui/api/execute", { method: "POST", json: { confirm: true } })).json();
    showAnswer(res);
    followJob(res.answer.job_id);
    say(`job ${res.answer.job_id} sent`);
  } catch (e) { say("execute failed: " + e.message, true); }
};

$("btn-cancel").onclick = async () => {
  try {
    const body = state.job ? { job_id: state.job } : {};
    const res = await (await api("/ui/api/cancel", { method: "POST", json: body })).json();
    say(`cancel sent for job ${res.job_id}`);
  } catch (e) { say("cancel failed: " + e.message, true); }
};

$("btn-stop").onclick = async () => {
  if (!confirm("STOP the executor's motion and clear its queue?")) return;
  try { await api("/ui/api/stop", { method: "POST", json: { confirm: true } }); say("stop sent"); }
  catch (e) { say("stop failed: " + e.message, true); }
};

$("show-rgb").onclick = () => setKind("rgb");
$("show-depth").onclick = () => setKind("depth");
function setKind(k) {
  state.kind = k;
  $("show-rgb").classList.toggle("on", k === "rgb"); $("show-depth").classList.toggle("on", k === "depth");
  if (state.frame) showFrame(state.frame);
}

// ---------------------------------------------------------------- jobs (server-sent events)
function followJob(jobId) {
  state.job = jobId;
  $("job-id").textContent = jobId || "";
  $("events").innerHTML = "";
  $("job-result").textContent = "running"; $("job-result").className = "muted";
  for (const ev of Object.values(state.events[jobId] || {}).sort((a, b) => a.seq - b.seq)) showEvent(ev);
}

function onEvent(ev) {
  if (ev.event_id) state.lastEventId = Math.max(state.lastEventId || 0, ev.event_id);
  const known = state.events[ev.job_id] || {};
  if (known[ev.seq]) return;  // already shown (a replay after reconnecting)
  (state.events[ev.job_id] = known)[ev.seq] = ev;
  if (state.job !== ev.job_id) followJob(ev.job_id);
  else showEvent(ev);
}

function showEvent(ev) {
  const li = document.createElement("li");
  li.value = ev.seq;
  li.className = ev.state + (ev.final ? " final" : "");
  li.textContent = `${ev.state}${ev.reason ? " - " + ev.reason : ""}` +
    ` (${new Date(ev.stamp * 1000).toLocaleTimeString()})`;
  $("events").appendChild(li);
  li.scrollIntoView({ block: "nearest" });
  if (ev.final) {
    $("job-result").textContent = `${ev.state}${ev.reason ? ": " + ev.reason : ""}`;
    $("job-result").className = ev.state;
  }
}

let streamAbort = null;
async function startEvents() {
  if (streamAbort) streamAbort.abort();
  const ctl = new AbortController(); streamAbort = ctl;
  try {
    // a stream lasts 15 s (so none holds up the service's shutdown); the next resumes after the last id
    const after = state.lastEventId ? `?after=${state.lastEventId}` : "";
    const r = await api("/ui/api/events" + after, { signal: ctl.signal, headers: { Accept: "text/event-stream" } });
    $("conn").textContent = "events: live"; $("conn").className = "pill ok";
    const reader = r.body.getReader(), dec = new TextDecoder();
    let buf = "";
    for (;;) {
      const { value, done } = await reader.read();
      if (done) break;
      buf += dec.decode(value, { stream: true });
      let i;
      while ((i = buf.indexOf("\n\n")) >= 0) {
        const block = buf.slice(0, i); buf = buf.slice(i + 2);
        const data = block.split("\n").filter((l) => l.startsWith("data:")).map((l) => l.slice(5).trim()).join("\n");
        if (data) onEvent(JSON.parse(data));
      }
    }
  } catch (e) {
    if (ctl.signal.aborted) return;
    $("conn").textContent = "events: " + e.message; $("conn").className = "pill bad";
    if (streamAbort === ctl) setTimeout(startEvents, 2000);
    return;
  }
  if (streamAbort === ctl) startEvents();  // the stream's normal end: resume at once
}

// ---------------------------------------------------------------- executor state
async function refreshState() {
  try {
    const s = await (await api("/ui/api/state")).json();
    $("cell").textContent = s.cell;
    const ex = s.states[0];
    const pill = $("exec-state");
    if (!s.alive.length) { pill.textContent = "executor: none alive"; pill.className = "pill bad"; }
    else if (ex) { pill.textContent = `executor: ${ex.state}`; pill.className = "pill " + (ex.state === "idle" ? "ok" : "busy"); }
    const rows = ex ? [["id", ex.executor_id], ["adapter", ex.adapter], ["state", ex.state],
      ["current job", ex.current_job || "-"], ["queue", `${ex.queue_length} / ${ex.queue_capacity}`],
      ["safety", ex.safety], ["last", ex.last_job ? `${ex.last_job} ${ex.last_state || ""}` : "-"],
      ["alive", s.alive.join(", ") || "none"]] : [["alive", s.alive.join(", ") || "none"]];
    if (ex && ex.objects_on_table !== null && ex.objects_on_table !== undefined) rows.push(["objects", ex.objects_on_table]);
    const dl = $("executor"); dl.innerHTML = "";
    for (const [k, v] of rows) {
      const dt = document.createElement("dt"), dd = document.createElement("dd");
      dt.textContent = k; dd.textContent = v; dl.append(dt, dd);
    }
  } catch (e) { $("exec-state").textContent = "executor: " + e.message; $("exec-state").className = "pill bad"; }
}

async function restore() {
  try {
    const last = await (await api("/ui/api/last")).json();
    for (const ev of last.events) {
      (state.events[ev.job_id] = state.events[ev.job_id] || {})[ev.seq] = ev;
      state.lastEventId = Math.max(state.lastEventId || 0, ev.event_id || 0);
    }
    const lastJob = last.events.length ? last.events[last.events.length - 1].job_id : null;
    if (lastJob) followJob(lastJob);
  } catch (_) { /* no key yet */ }
}

restore().then(startEvents);
refreshFrame(true); refreshState();
setInterval(refreshFrame, 2000);
setInterval(refreshState, 2000);
