// The storyboard editor: frames with a draggable stick figure and pen trajectories (the
// previous frame's keypose as an onion skin, undo and redo), sent to POST /api/animate; each
// clip is played as soon as it is generated (the server's previews), each junction's blend
// replacing its linear stand-in, as a 3D stick figure with a yaw control and a timeline, the
// sketch of the current clip drawn beside it; the editing loop drags a clip's pelvis path.
// A new Animate replaces the job still running. Keys: space plays or pauses, the arrows step a
// frame, Ctrl+Z / Ctrl+Shift+Z (or Ctrl+Y) undo and redo.
"use strict";

const JOINTS = ["pelvis", "left_hip", "right_hip", "spine1", "left_knee", "right_knee", "spine2",
  "left_ankle", "right_ankle", "spine3", "left_foot", "right_foot", "neck", "left_collar",
  "right_collar", "head", "left_shoulder", "right_shoulder", "left_elbow", "right_elbow",
  "left_wrist", "right_wrist"];
const PARENTS = [-1, 0, 0, 0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 9, 9, 12, 13, 14, 16, 17, 18, 19];
const LEFT = [1, 4, 7, 10, 13, 16, 18, 20];
const RIGHT = [2, 5, 8, 11, 14, 17, 19, 21];
const SIZE = 400;
// the rest pose, seen from the front, canvas pixels
const REST = [[200, 210], [215, 215], [185, 215], [200, 190], [218, 275], [182, 275], [200, 170],
  [220, 335], [180, 335], [200, 150], [222, 350], [178, 350], [200, 125], [210, 130],
  [190, 130], [200, 100], [225, 135], [175, 135], [232, 172], [168, 172], [236, 208], [164, 208]];

const $ = (id) => document.getElementById(id);
const colour = (j) => LEFT.includes(j) ? "#2858c8" : RIGHT.includes(j) ? "#c83228" : "#333";

// the camera a frame is drawn through unless it says otherwise: nearly front-on
const CAMERA = { pitch_deg: 10, yaw_deg: 0, scale: 1 };

function newFrame(action) {
  return { action, pose: REST.map((p) => p.slice()), strokes: [], frames: 40, camera: { ...CAMERA } };
}

const state = { frames: [newFrame("walk"), newFrame("jump")], selected: 0, job: null,
  joints: null, record: null, frame: 0, playing: false, drag: null, path: null, moved: null,
  running: null, generation: 0, undo: [], redo: [] };

// ---- undo and redo: snapshots of the frames, taken before each change -----------------

const snapshot = () => JSON.stringify({ frames: state.frames, selected: state.selected });

function remember() {
  state.undo.push(snapshot());
  if (state.undo.length > 100) state.undo.shift();
  state.redo = [];
}

function restore(from, to) {
  if (!from.length) return;
  to.push(snapshot());
  const s = JSON.parse(from.pop());
  state.frames = s.frames; state.selected = s.selected;
  refresh();
}

const undo = () => restore(state.undo, state.redo);
const redo = () => restore(state.redo, state.undo);

// ---- the storyboard --------------------------------------------------------------------

function storyboard() {
  return { frames: state.frames.map((f) => {
    const keypose = {};
    f.pose.forEach((p, j) => { keypose[JOINTS[j]] = [Math.round(p[0]), Math.round(p[1])]; });
    const half = Math.floor(f.frames / 2);
    const span = (s) => s === "start" ? { start: { frames: half } } : s === "end" ? { end: { frames: half } } : "clip";
    return { action: f.action, canvas: { width: SIZE, height: SIZE }, keypose, frames: f.frames,
      camera: f.camera,
      trajectories: f.strokes.map((s) => ({ joint: s.joint, points: s.points, span: span(s.span) })) };
  }) };
}

function loadStoryboard(board) {
  remember();
  state.frames = board.frames.map((fr) => {
    const f = newFrame(fr.action);
    const sx = SIZE / fr.canvas.width, sy = SIZE / fr.canvas.height;
    for (const [name, p] of Object.entries(fr.keypose || {})) {
      const j = JOINTS.indexOf(name);
      if (j >= 0) f.pose[j] = [p[0] * sx, p[1] * sy];
    }
    f.frames = fr.frames || 40;
    f.camera = { ...CAMERA, ...(fr.camera || {}) };
    f.strokes = (fr.trajectories || []).map((t) => ({ joint: t.joint, span: "clip",
      points: t.points.map((p) => [p[0] * sx, p[1] * sy]) }));
    return f;
  });
  state.selected = 0;
  refresh();
}

// ---- the sketch canvas -----------------------------------------------------------------

function drawSketch() {
  const ctx = $("sketch").getContext("2d");
  const f = state.frames[state.selected];
  ctx.clearRect(0, 0, SIZE, SIZE);
  // onion skin: the previous frame's keypose, faint
  const prev = state.frames[state.selected - 1];
  if (prev) {
    ctx.strokeStyle = "#ccc"; ctx.lineWidth = 2;
    for (let j = 1; j < JOINTS.length; j++) {
      const a = prev.pose[PARENTS[j]], b = prev.pose[j];
      ctx.beginPath(); ctx.moveTo(a[0], a[1]); ctx.lineTo(b[0], b[1]); ctx.stroke();
    }
  }
  ctx.lineWidth = 4;
  for (const s of f.strokes) {
    ctx.strokeStyle = "#3a3";
    ctx.beginPath();
    s.points.forEach((p, i) => i ? ctx.lineTo(p[0], p[1]) : ctx.moveTo(p[0], p[1]));
    ctx.stroke();
  }
  ctx.lineWidth = 3;
  for (let j = 1; j < JOINTS.length; j++) {
    const a = f.pose[PARENTS[j]], b = f.pose[j];
    ctx.strokeStyle = colour(j);
    ctx.beginPath(); ctx.moveTo(a[0], a[1]); ctx.lineTo(b[0], b[1]); ctx.stroke();
  }
  f.pose.forEach((p, j) => {
    ctx.fillStyle = colour(j);
    ctx.beginPath(); ctx.arc(p[0], p[1], 4, 0, 2 * Math.PI); ctx.fill();
  });
}

function refresh() {
  const strip = $("strip");
  strip.innerHTML = "";
  state.frames.forEach((f, i) => {
    const b = document.createElement("button");
    b.className = "frame" + (i === state.selected ? " selected" : "");
    b.textContent = `${i + 1}: ${f.action}`;
    b.onclick = () => { state.selected = i; refresh(); };
    strip.appendChild(b);
  });
  const f = state.frames[state.selected];
  $("action").value = f.action;
  $("frames").value = f.frames;
  $("pitch").value = f.camera.pitch_deg;
  $("cam-yaw").value = f.camera.yaw_deg;
  drawSketch();
}

function canvasPoint(canvas, e) {
  const r = canvas.getBoundingClientRect();
  return [(e.clientX - r.left) * canvas.width / r.width, (e.clientY - r.top) * canvas.height / r.height];
}

function setupSketch() {
  const canvas = $("sketch");
  canvas.addEventListener("pointerdown", (e) => {
    const p = canvasPoint(canvas, e);
    const f = state.frames[state.selected];
    const mode = document.querySelector("input[name=mode]:checked").value;
    remember();
    if (mode === "pose") {
      let best = -1, dist = 12;
      f.pose.forEach((q, j) => { const d = Math.hypot(q[0] - p[0], q[1] - p[1]); if (d < dist) { dist = d; best = j; } });
      if (best >= 0) state.drag = { joint: best };
    } else {
      const stroke = { joint: $("pen-joint").value, span: $("pen-span").value, points: [p.map(Math.round)] };
      f.strokes.push(stroke);
      state.drag = { stroke };
    }
    canvas.setPointerCapture(e.pointerId);
  });
  canvas.addEventListener("pointermove", (e) => {
    if (!state.drag) return;
    const p = canvasPoint(canvas, e).map((v) => Math.min(SIZE, Math.max(0, v)));
    const f = state.frames[state.selected];
    if (state.drag.joint !== undefined) f.pose[state.drag.joint] = p;
    else state.drag.stroke.points.push(p.map(Math.round));
    drawSketch();
  });
  const end = () => { state.drag = null; drawSketch(); };
  canvas.addEventListener("pointerup", end);
  canvas.addEventListener("pointercancel", end);
}

// ---- jobs ------------------------------------------------------------------------------

// what the page says of each refusal the API can give
function explain(status, text, headers) {
  switch (status) {
    case 400: return `the server refused the storyboard: ${text}`;
    case 401: return "this page needs the server's token: open the address s2a serve printed (with ?token=…)";
    case 403: return `refused: ${text}`;
    case 404: return `not found: ${text}`;
    case 409: return `too late: ${text}`;
    case 413: return "the storyboard is too large for the server (1 MiB at most)";
    case 415: return "the request was not sent as JSON";
    case 429: return `the server is busy: try again in ${headers.get("Retry-After") || "a few"} s`;
    default: return `the server failed (${status}): ${text}`;
  }
}

function say(message, error) {
  $("status").textContent = message;
  $("status").className = error ? "error" : "";
}

// JSON from `url`, or null with the refusal said
async function getJson(url) {
  const r = await fetch(url);
  if (!r.ok) { say(explain(r.status, await r.text(), r.headers), true); return null; }
  return r.json();
}

// shows the joints `[T][22][3]` with clips starting at `starts`
function show(joints, starts, board) {
  state.joints = joints;
  const t = joints.length;
  state.record = { storyboard: board, clips: starts.map((s, i) => ({ frames: [s, starts[i + 1] || t],
    action: board.frames[i] ? board.frames[i].action : "" })) };
  state.frame = Math.min(state.frame, t - 1);
  $("scrub").max = t - 1;
  $("frame-count").textContent = String(t);
  drawPlayer();
}

async function poll(job, generation, board, started) {
  let shown = 0;
  for (;;) {
    if (generation !== state.generation) return null;
    const s = await getJson(`/api/jobs/${job}`);
    if (!s) return null;
    if (s.state === "queued") say(`queued (place ${s.place})`);
    if (s.state === "running") {
      const st = s.step;
      say(st ? `running: ${Object.keys(st)[0]} ${Object.values(st)[0].done}/${Object.values(st)[0].of}` : "running");
      if (s.previews > shown) {
        const p = await getJson(`/api/jobs/${job}/preview`);
        if (p && generation === state.generation && p.version > shown) {
          shown = p.version;
          show(p.joints, p.starts, board);
          if ($("first-clip").textContent === "-") $("first-clip").textContent = String(Math.round(performance.now() - started));
        }
      }
    }
    if (s.state === "failed") { say(`failed: ${s.error}`, true); return null; }
    if (s.state === "cancelled") return null;
    if (s.state === "done") return s.record;
    await new Promise((r) => setTimeout(r, 100));
  }
}

function readNpy(buffer) {
  const bytes = new Uint8Array(buffer);
  const headerLen = bytes[8] | (bytes[9] << 8);
  const header = new TextDecoder().decode(bytes.slice(10, 10 + headerLen));
  const shape = header.match(/\(([^)]*)\)/)[1].split(",").filter((s) => s.trim()).map(Number);
  return { shape, data: new Float32Array(buffer.slice(10 + headerLen)) };
}

async function showResult(job, record) {
  const r = await fetch(`/api/jobs/${job}/files/animation.joints.npy`);
  if (!r.ok) { say(explain(r.status, await r.text(), r.headers), true); return; }
  const npy = readNpy(await r.arrayBuffer());
  const [t, j] = npy.shape;
  state.joints = Array.from({ length: t }, (_, f) => Array.from({ length: j }, (_, k) => {
    const o = (f * j + k) * 3; return [npy.data[o], npy.data[o + 1], npy.data[o + 2]];
  }));
  state.record = record; state.job = job; state.frame = Math.min(state.frame, t - 1); state.moved = null;
  $("scrub").max = t - 1;
  $("frame-count").textContent = String(t);
  say(`done: ${record.clips.length} clips, ${t} frames`);
  const links = ["animation.bvh", "animation.gif", "animation.joints.npy", "animation.features.npy", "storyboard.json", "animation.json"];
  $("downloads").innerHTML = links.map((n) => `<a href="/api/jobs/${job}/files/${n}" download>${n}</a>`).join("");
  drawPlayer();
}

// submits `body` to `url`; a newer submission replaces a job still running
async function submit(url, body) {
  const started = performance.now();
  const generation = ++state.generation;
  say("sending");
  $("first-clip").textContent = "-";
  const replaces = url === "/api/animate" && state.running !== null ? `?replaces=${state.running}` : "";
  const r = await fetch(url + replaces, { method: "POST", headers: { "Content-Type": "application/json" }, body: JSON.stringify(body) });
  if (!r.ok) { say(explain(r.status, await r.text(), r.headers), true); return; }
  const { job } = await r.json();
  state.running = job;
  const board = url === "/api/animate" ? body : state.record.storyboard;
  const record = await poll(job, generation, board, started);
  if (state.running === job) state.running = null;
  if (record && generation === state.generation) {
    await showResult(job, record);
    $("latency").textContent = String(Math.round(performance.now() - started));
  }
}

// ---- the player ------------------------------------------------------------------------

function project(p) {
  const yaw = Number($("yaw").value) * Math.PI / 180, pitch = 15 * Math.PI / 180;
  const x = Math.cos(yaw) * p[0] + Math.sin(yaw) * p[2];
  const z = -Math.sin(yaw) * p[0] + Math.cos(yaw) * p[2];
  const y = Math.cos(pitch) * p[1] - Math.sin(pitch) * z;
  const c = state.centre;
  return [SIZE / 2 + (x - c[0]) * 90, SIZE * 0.85 - (y - c[1]) * 90];
}

function clipOf(frame) {
  const clips = state.record ? state.record.clips : [];
  return clips.findIndex((c) => frame >= c.frames[0] && frame < c.frames[1]);
}

function drawPlayer() {
  const ctx = $("player").getContext("2d");
  ctx.clearRect(0, 0, SIZE, SIZE);
  if (!state.joints) return;
  const pose = state.joints[state.frame];
  const all = state.joints.map((q) => q[0]);
  state.centre = [all.reduce((s, p) => s + p[0], 0) / all.length, 0, all.reduce((s, p) => s + p[2], 0) / all.length];
  const k = clipOf(state.frame);
  $("frame-now").textContent = String(state.frame);
  $("clip-now").textContent = k >= 0 ? `${k + 1}: ${state.record.clips[k].action}` : "-";
  // the pelvis path of the clip being edited, orange; a dragged point in green
  const edit = state.record.clips[Number($("edit-clip").value)];
  if (edit) {
    ctx.strokeStyle = "#f0a000"; ctx.lineWidth = 2; ctx.beginPath();
    for (let f = edit.frames[0]; f < edit.frames[1]; f++) {
      const q = project(state.joints[f][0]);
      f === edit.frames[0] ? ctx.moveTo(q[0], q[1]) : ctx.lineTo(q[0], q[1]);
    }
    ctx.stroke();
    if (state.moved) {
      const q = project(state.moved.to);
      ctx.fillStyle = "#3a3"; ctx.beginPath(); ctx.arc(q[0], q[1], 6, 0, 2 * Math.PI); ctx.fill();
    }
  }
  ctx.lineWidth = 3;
  for (let j = 1; j < pose.length; j++) {
    const a = project(pose[PARENTS[j]]), b = project(pose[j]);
    ctx.strokeStyle = colour(j);
    ctx.beginPath(); ctx.moveTo(a[0], a[1]); ctx.lineTo(b[0], b[1]); ctx.stroke();
  }
  const h = project(pose[15]);
  ctx.fillStyle = "#333"; ctx.beginPath(); ctx.arc(h[0], h[1], 6, 0, 2 * Math.PI); ctx.fill();
  if (k >= 0) drawInset(ctx, k);
}

// the current clip's sketch, as it was drawn, in the player's top-left corner
function drawInset(ctx, k) {
  const board = state.record.storyboard, fr = board.frames[k];
  const s = 110 / Math.max(fr.canvas.width, fr.canvas.height);
  ctx.strokeStyle = "#bbb"; ctx.lineWidth = 1; ctx.strokeRect(4, 4, fr.canvas.width * s, fr.canvas.height * s);
  ctx.strokeStyle = "#3a3"; ctx.lineWidth = 2;
  for (const t of fr.trajectories || []) {
    ctx.beginPath();
    t.points.forEach((p, i) => i ? ctx.lineTo(4 + p[0] * s, 4 + p[1] * s) : ctx.moveTo(4 + p[0] * s, 4 + p[1] * s));
    ctx.stroke();
  }
  ctx.strokeStyle = "#8a8"; ctx.lineWidth = 1.5;
  for (let j = 1; j < JOINTS.length; j++) {
    const a = (fr.keypose || {})[JOINTS[PARENTS[j]]], b = (fr.keypose || {})[JOINTS[j]];
    if (!a || !b) continue;
    ctx.beginPath(); ctx.moveTo(4 + a[0] * s, 4 + a[1] * s); ctx.lineTo(4 + b[0] * s, 4 + b[1] * s); ctx.stroke();
  }
}

function togglePlay() {
  state.playing = !state.playing;
  const step = () => {
    if (!state.playing || !state.joints) return;
    state.frame = (state.frame + 1) % state.joints.length;
    $("scrub").value = state.frame;
    drawPlayer();
    setTimeout(step, 50);
  };
  step();
}

function stepFrame(d) {
  if (!state.joints) return;
  state.frame = (state.frame + d + state.joints.length) % state.joints.length;
  $("scrub").value = state.frame;
  drawPlayer();
}

function setupKeys() {
  document.addEventListener("keydown", (e) => {
    const typing = ["INPUT", "SELECT", "TEXTAREA"].includes(document.activeElement.tagName)
      && document.activeElement.type !== "radio" && document.activeElement.type !== "range";
    const z = e.key === "z" || e.key === "Z";
    if ((e.ctrlKey || e.metaKey) && (z || e.key === "y")) {
      if (typing) return;
      e.preventDefault();
      if (e.key === "y" || e.shiftKey) redo(); else undo();
      return;
    }
    if (typing) return;
    if (e.key === " ") { e.preventDefault(); togglePlay(); }
    if (e.key === "ArrowRight") { e.preventDefault(); stepFrame(1); }
    if (e.key === "ArrowLeft") { e.preventDefault(); stepFrame(-1); }
  });
}

function setupPlayer() {
  $("scrub").addEventListener("input", () => { state.frame = Number($("scrub").value); drawPlayer(); });
  $("yaw").addEventListener("input", drawPlayer);
  $("edit-clip").addEventListener("input", drawPlayer);
  $("play").onclick = togglePlay;
  // drag a point of the edited clip's pelvis path: the move is in the ground plane
  const canvas = $("player");
  canvas.addEventListener("pointerdown", (e) => {
    const edit = state.record && state.record.clips[Number($("edit-clip").value)];
    if (!edit) return;
    const p = canvasPoint(canvas, e);
    let best = -1, dist = 10;
    for (let f = edit.frames[0]; f < edit.frames[1]; f++) {
      const q = project(state.joints[f][0]);
      const d = Math.hypot(q[0] - p[0], q[1] - p[1]);
      if (d < dist) { dist = d; best = f; }
    }
    if (best < 0) return;
    state.drag = { frame: best, from: p, origin: state.joints[best][0].slice() };
    canvas.setPointerCapture(e.pointerId);
  });
  canvas.addEventListener("pointermove", (e) => {
    if (!state.drag || state.drag.frame === undefined) return;
    const p = canvasPoint(canvas, e);
    const yaw = Number($("yaw").value) * Math.PI / 180;
    const dx = (p[0] - state.drag.from[0]) / 90, dz = (p[1] - state.drag.from[1]) / 90 / Math.sin(15 * Math.PI / 180) / 4;
    const o = state.drag.origin;
    state.moved = { frame: state.drag.frame, to: [o[0] + Math.cos(yaw) * dx - Math.sin(yaw) * dz, o[1], o[2] + Math.sin(yaw) * dx + Math.cos(yaw) * dz] };
    drawPlayer();
  });
  canvas.addEventListener("pointerup", () => { state.drag = null; });
}

// ---- wiring ----------------------------------------------------------------------------

async function main() {
  const words = (await getJson("/api/words")) || [];
  $("words").innerHTML = words.map((w) => `<option value="${w}">`).join("");
  setupSketch();
  setupPlayer();
  setupKeys();
  const edited = (id, apply) => {
    $(id).addEventListener("focus", remember);
    $(id).addEventListener("input", () => { apply(state.frames[state.selected], $(id).value); });
  };
  edited("action", (f, v) => { f.action = v; refresh(); });
  edited("frames", (f, v) => { f.frames = Number(v); });
  edited("pitch", (f, v) => { f.camera.pitch_deg = Number(v); });
  edited("cam-yaw", (f, v) => { f.camera.yaw_deg = Number(v); });
  $("undo").onclick = undo;
  $("redo").onclick = redo;
  $("add").onclick = () => { remember(); state.frames.splice(state.selected + 1, 0, newFrame("walk")); state.selected += 1; refresh(); };
  $("remove").onclick = () => { if (state.frames.length > 1) { remember(); state.frames.splice(state.selected, 1); state.selected = Math.max(0, state.selected - 1); refresh(); } };
  const swap = (d) => { const i = state.selected, k = i + d; if (k < 0 || k >= state.frames.length) return; remember(); [state.frames[i], state.frames[k]] = [state.frames[k], state.frames[i]]; state.selected = k; refresh(); };
  $("left").onclick = () => swap(-1);
  $("right").onclick = () => swap(1);
  $("clear").onclick = () => { remember(); state.frames[state.selected].strokes = []; drawSketch(); };
  $("load").addEventListener("change", async (e) => loadStoryboard(JSON.parse(await e.target.files[0].text())));
  $("save").onclick = () => {
    const a = document.createElement("a");
    a.href = URL.createObjectURL(new Blob([JSON.stringify(storyboard(), null, 2)], { type: "application/json" }));
    a.download = "storyboard.json"; a.click();
  };
  $("animate").onclick = () => submit("/api/animate", storyboard());
  $("regenerate").onclick = () => {
    if (!state.moved || state.job === null) { say("drag a point of the orange path first", true); return; }
    const clip = Number($("edit-clip").value), c = state.record.clips[clip];
    const o = state.joints[state.moved.frame][0], t = state.moved.to;
    // the move in the clip's own frame (its first frame faces +z, its left along +x)
    const p = state.joints[c.frames[0]];
    const theta = Math.atan2(p[1][2] - p[2][2] + p[16][2] - p[17][2], p[1][0] - p[2][0] + p[16][0] - p[17][0]);
    const dx = t[0] - o[0], dz = t[2] - o[2];
    const cx = Math.cos(theta) * dx + Math.sin(theta) * dz, cz = -Math.sin(theta) * dx + Math.cos(theta) * dz;
    const move = `pelvis:${state.moved.frame - c.frames[0]}:${cx.toFixed(3)},0,${cz.toFixed(3)}`;
    submit(`/api/jobs/${state.job}/edit`, { clip, moves: [move] });
  };
  refresh();
}

main();
