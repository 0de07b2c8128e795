// Dashboard of the vacuum recovery lab: controls, 2D placement map, tree, log, banner.
// Plain browser JavaScript, no build step and no outside assets. Everything it shows comes from
// the REST API (/api/...) and the event stream (WS /api/events); the 3D view is viser's own
// page in an iframe.
"use strict";

const $ = (id) => document.getElementById(id);

const ui = {
  maps: new Map(),          // name -> MapInfo
  fmea: [],                 // FMEA rows
  snap: null,               // latest RunSnapshot (or null: no run yet)
  mapName: null,            // map drawn on the canvas
  tool: null,               // "doorway" | "cable" | null
  cableStart: null,         // [r, c] of the first click in cable mode
  hover: null,              // [r, c] under the mouse
  treeTimer: null,
  ws: null,
  wsBackoff: 500,
  lastTreeKey: "",
};
window.dashboard = ui;      // read by the browser test (route cells, state)

// -- REST ------------------------------------------------------------------------------------
async function api(method, path, body) {
  const init = { method, headers: {} };
  if (body !== undefined) {
    init.headers["Content-Type"] = "application/json";
    init.body = JSON.stringify(body);
  }
  const res = await fetch(path, init);
  const text = await res.text();
  const data = text ? JSON.parse(text) : null;
  if (!res.ok) {
    const err = new Error((data && data.detail) || `${res.status} ${res.statusText}`);
    err.status = res.status;
    throw err;
  }
  return data;
}

let toastTimer = null;
function toast(message, kind = "warn") {
  const el = $("toast");
  el.textContent = message;
  el.dataset.kind = kind;
  el.hidden = false;
  clearTimeout(toastTimer);
  toastTimer = setTimeout(() => { el.hidden = true; }, kind === "ok" ? 2500 : 6000);
}

async function act(fn, okMessage) {
  try {
    const out = await fn();
    if (okMessage) toast(typeof okMessage === "function" ? okMessage(out) : okMessage, "ok");
    return out;
  } catch (err) {
    toast(err.message);
    return null;
  }
}

// -- formatting ------------------------------------------------------------------------------
function clock(seconds) {
  const s = Math.max(0, Math.floor(seconds || 0));
  return `${Math.floor(s / 60)}:${String(s % 60).padStart(2, "0")}`;
}
const DETAIL_STATES = ["recovering", "awaiting_intervention"];
const words = (s) => String(s || "").replaceAll("_", " ");
const active = (s) => s && ["cleaning", "paused", "returning", "error"].includes(s.state);

// -- start-up --------------------------------------------------------------------------------
async function boot() {
  const [health, maps, fmea] = await Promise.all([
    api("GET", "/api/health"), api("GET", "/api/maps"), api("GET", "/api/fmea"),
  ]);
  for (const m of maps) ui.maps.set(m.name, m);
  const select = $("map-select");
  for (const m of maps) {
    const opt = document.createElement("option");
    opt.value = m.name;
    opt.textContent = `${words(m.name)} (${m.reachable_cells} cells)`;
    select.append(opt);
  }
  select.value = health.map;
  ui.mapName = health.map;
  ui.fmea = fmea;
  const causes = $("cause-select");
  for (const row of fmea) {
    const opt = document.createElement("option");
    opt.value = row.cause;
    opt.textContent = words(row.cause);
    causes.append(opt);
  }
  showSolution();
  setViewer(health.viser_port);
  try {
    render(await api("GET", "/api/runs/current"));
  } catch (err) {
    if (err.status !== 409) throw err;
    render(null);
  }
  connect();
  ui.treeTimer = setInterval(refreshTree, 400);
  window.addEventListener("resize", drawMap);
}

function setViewer(port) {
  const frame = $("viser");
  if (!port) {
    $("viser-wait").textContent = "3D view is off on this server";
    return;
  }
  frame.addEventListener("load", () => { $("viser-wait").hidden = true; }, { once: true });
  frame.src = `${location.protocol}//${location.hostname}:${port}/`;
}

// -- event stream ----------------------------------------------------------------------------
function connect() {
  const proto = location.protocol === "https:" ? "wss" : "ws";
  const ws = new WebSocket(`${proto}://${location.host}/api/events`);
  ui.ws = ws;
  ws.onopen = () => { ui.wsBackoff = 500; setConn(true); };
  ws.onclose = () => {
    setConn(false);
    setTimeout(connect, ui.wsBackoff);
    ui.wsBackoff = Math.min(ui.wsBackoff * 2, 8000);
  };
  ws.onmessage = (msg) => {
    const event = JSON.parse(msg.data);
    if (event.type === "snapshot" || event.type === "hello") {
      if (event.data) render(event.data);
      return;
    }
    if (event.type === "dropped") return;
    logEvent(event);
  };
}

function setConn(ok) {
  const el = $("conn");
  el.dataset.ok = String(ok);
  el.textContent = ok ? "live" : "offline";
}

// -- rendering a snapshot --------------------------------------------------------------------
function render(snap) {
  const previous = ui.snap;
  ui.snap = snap;
  // Only the two known details recolour the pill; other details are free text (why it stopped).
  const label = snap ? (DETAIL_STATES.includes(snap.detail) ? snap.detail : snap.state) : "idle";
  const pill = $("state");
  pill.dataset.state = label;
  pill.textContent = snap ? words(label) : "no run";
  const why = snap && snap.detail && !DETAIL_STATES.includes(snap.detail) ? snap.detail : "";
  $("top-detail").textContent = why;
  pill.title = why;
  if (snap && snap.map_name !== ui.mapName && ui.maps.has(snap.map_name)) ui.mapName = snap.map_name;
  $("top-map").textContent = words(ui.mapName || "–");
  $("top-time").textContent = clock(snap ? snap.sim_time : 0);
  $("top-rtf").textContent = snap
    ? `${snap.real_time_factor.toFixed(1)}× real time${snap.speed === "max" ? " (max)" : ""}`
    : "–";
  const pct = snap ? snap.coverage * 100 : 0;
  const bar = $("coverage-bar");
  bar.style.width = `${pct.toFixed(1)}%`;
  bar.dataset.done = String(Boolean(snap && snap.state === "docked"));
  $("coverage").textContent = `${pct.toFixed(1)}%`;
  $("cells").textContent = snap ? `${snap.cleaned_cells} / ${snap.reachable_cells}` : "–";
  $("recoveries").textContent = snap ? String(snap.recoveries.length) : "0";

  const running = active(snap);
  $("pause").disabled = !(running && snap.state !== "paused");
  $("resume").disabled = !(snap && snap.state === "paused");
  $("stop").disabled = !running;
  $("start").textContent = running ? "Restart" : "Start";
  for (const id of ["tool-doorway", "tool-cable", "flip", "inject"]) $(id).disabled = !running;
  $("auto-place").disabled = !(running && ui.tool);
  if (!running && ui.tool) setTool(null);
  if (snap && snap.speed !== undefined && document.activeElement !== $("speed-select")) {
    $("speed-select").value = String(snap.speed === "max" ? "max" : Math.round(snap.speed));
  }
  renderBanner(snap);
  drawMap();
  if (!previous || !snap || previous.id !== snap.id) ui.lastTreeKey = "";
}

function renderBanner(snap) {
  const pending = snap ? snap.pending_interventions.filter((i) => !i.acknowledged) : [];
  const banner = $("banner");
  if (!pending.length) {
    banner.hidden = true;
    return;
  }
  const first = pending[0];
  $("banner-title").textContent = first.message;
  $("banner-detail").textContent =
    `cause: ${words(first.cause)} · since ${clock(first.since)} sim` +
    ` (${new Date(first.since_wall * 1000).toLocaleTimeString()})`;
  banner.dataset.id = String(first.id);
  banner.hidden = false;
}

// -- behaviour tree --------------------------------------------------------------------------
async function refreshTree() {
  if (!ui.snap || document.hidden) return;
  let tree;
  try {
    tree = await api("GET", "/api/runs/current/tree");
  } catch {
    return;
  }
  const key = JSON.stringify(tree);
  if (key === ui.lastTreeKey) return;
  ui.lastTreeKey = key;
  $("tree-name").textContent = tree.tree;
  const list = $("tree");
  list.replaceChildren();
  if (!tree.nodes.length) {
    const li = document.createElement("li");
    li.className = "tree-empty";
    li.textContent = "no tree is ticking";
    list.append(li);
    return;
  }
  const depth = new Map();
  for (const node of tree.nodes) {
    const d = node.parent === null ? 0 : (depth.get(node.parent) ?? 0) + 1;
    depth.set(node.id, d);
    const li = document.createElement("li");
    li.dataset.status = node.status;
    li.style.paddingLeft = `${d * 14}px`;
    li.title = `${node.type}: ${node.status}`;
    const dot = document.createElement("span");
    dot.className = "dot";
    const name = document.createElement("span");
    name.textContent = node.name;
    const type = document.createElement("span");
    type.className = "type";
    type.textContent = node.type;
    li.append(dot, name, type);
    list.append(li);
  }
}

// -- event log -------------------------------------------------------------------------------
const TONES = {
  state_changed: (e) => e.data.detail || e.data.state,
  detection: () => "error",
  fmea_match: () => "recovering",
  intervention_raised: () => "awaiting_intervention",
  intervention_acked: () => "cleaning",
  recovery_started: () => "recovering",
  recovery_finished: (e) => (e.data.outcome === "succeeded" || e.data.outcome === "success" ? "docked" : "error"),
  error_state_entered: () => "recovering",
  error_state_ended: () => "cleaning",
  run_finished: (e) => (e.data.success ? "docked" : "error"),
  anomaly_changed: () => "paused",
};

function describe(event) {
  const d = event.data || {};
  switch (event.type) {
    case "state_changed": return `state ${words(d.previous)} → ${words(d.state)}${d.detail ? ` (${words(d.detail)})` : ""}`;
    case "detection": return `detected ${words(d.cause)}${d.cells && d.cells.length ? ` at ${JSON.stringify(d.cells[0])}` : ""}`;
    case "fmea_match": return `FMEA: ${words(d.cause)} → ${d.solution_kind === "manual" ? "manual" : `tree ${d.solution}`} (${d.severity_level})`;
    case "intervention_raised": return `manual intervention: ${d.message || words(d.cause)}`;
    case "intervention_acked": return `intervention ${d.intervention_id} acknowledged (${d.by})`;
    case "recovery_started": return `recovery ${d.tree || ""} started for ${words(d.cause)}`;
    case "recovery_finished": return `recovery ${d.tree || ""} ${words(d.outcome || "finished")}`;
    case "tree_started": return `tree ${d.tree} started (${d.instructions} instructions)`;
    case "tree_finished": return `tree ${d.tree} ${String(d.status).toLowerCase()}`;
    case "plan_made": return `route ${d.source === "repaired" ? "repaired" : "planned"}: ${d.moves} moves from ${JSON.stringify(d.start)}`;
    case "anomaly_changed": return `anomaly ${d.anomaly} ${d.action}`;
    case "error_state_entered": return `error state: ${words(d.reason)}`;
    case "error_state_ended": return `coverage resumed${d.replan ? " with a new route" : ""}`;
    case "run_finished": return `run finished: ${words(d.state)}, coverage ${(100 * (d.coverage || 0)).toFixed(1)}%`;
    default: return `${words(event.type)} ${JSON.stringify(d)}`;
  }
}

function logEvent(event) {
  const list = $("log");
  const li = document.createElement("li");
  li.dataset.type = event.type;
  const tone = TONES[event.type];
  if (tone) li.dataset.tone = tone(event) || "";
  const time = document.createElement("time");
  time.textContent = clock(event.sim_time);
  const text = document.createElement("span");
  text.textContent = describe(event);
  li.append(time, text);
  list.prepend(li);
  while (list.children.length > 300) list.lastChild.remove();
}

// -- 2D map ----------------------------------------------------------------------------------
const COLOURS = {
  wall: "#334155", floor: "#e2e8f0", unreachable: "#94a3b8", clean: "#7dc4f0",
  route: "#2563eb", door: "#facc15", doorHover: "#f59e0b", anomaly: "#ea580c",
  robot: "#0f172a", heading: "#facc15", dock: "#15803d", pick: "#ea580c",
};

function geometry() {
  const map = ui.maps.get(ui.mapName);
  const canvas = $("map-canvas");
  if (!map) return null;
  const width = canvas.clientWidth || 360;
  const px = Math.max(3, Math.floor(width / map.cols));
  return { map, canvas, px, w: px * map.cols, h: px * map.rows };
}

function drawMap() {
  const g = geometry();
  if (!g) return;
  const { map, canvas, px } = g;
  const dpr = window.devicePixelRatio || 1;
  if (canvas.width !== Math.round(g.w * dpr) || canvas.height !== Math.round(g.h * dpr)) {
    canvas.width = Math.round(g.w * dpr);
    canvas.height = Math.round(g.h * dpr);
    canvas.style.height = `${g.h}px`;
  }
  const ctx = canvas.getContext("2d");
  ctx.setTransform(dpr, 0, 0, dpr, 0, 0);
  ctx.fillStyle = COLOURS.wall;
  ctx.fillRect(0, 0, g.w, g.h);
  const cell = (r, c, colour, inset = 0) => {
    ctx.fillStyle = colour;
    ctx.fillRect(c * px + inset, r * px + inset, px - 2 * inset, px - 2 * inset);
  };
  map.grid.forEach((line, r) => {
    for (let c = 0; c < line.length; c++) {
      if (line[c] === ".") cell(r, c, COLOURS.floor);
      else if (line[c] === "x") cell(r, c, COLOURS.unreachable);
    }
  });
  const snap = ui.snap && ui.snap.map_name === map.name ? ui.snap : null;
  if (snap) for (const [r, c] of snap.cleaned) cell(r, c, COLOURS.clean);
  if (ui.tool === "doorway") {
    for (const [r, c] of map.doorway_cells) cell(r, c, COLOURS.door);
    if (ui.hover && isDoorway(map, ui.hover)) {
      const door = map.doorways.find((d) => d.cells.some(([r, c]) => r === ui.hover[0] && c === ui.hover[1]));
      for (const [r, c] of door.cells) cell(r, c, COLOURS.doorHover);
    }
  }
  cell(map.dock[0], map.dock[1], COLOURS.dock, Math.max(1, px / 5));
  if (snap && snap.route_ahead.length > 1) {
    ctx.strokeStyle = COLOURS.route;
    ctx.lineWidth = Math.max(1.5, px / 4);
    ctx.lineJoin = "round";
    ctx.beginPath();
    snap.route_ahead.forEach(([r, c], i) => {
      const x = c * px + px / 2, y = r * px + px / 2;
      if (i === 0) ctx.moveTo(x, y); else ctx.lineTo(x, y);
    });
    ctx.stroke();
  }
  if (snap) {
    for (const a of snap.anomalies) {
      for (const [r, c] of a.cells) cell(r, c, COLOURS.anomaly, Math.max(1, px / 4));
    }
  }
  if (ui.tool === "cable" && ui.cableStart) {
    const end = ui.hover || ui.cableStart;
    for (const [r, c] of straightRun(ui.cableStart, end)) cell(r, c, COLOURS.pick, Math.max(1, px / 6));
  }
  if (snap) drawRobot(ctx, map, snap.pose, px);
}

function drawRobot(ctx, map, pose, px) {
  // The pose is in world metres; the map canvas is in cells (row 0 at the top).
  const [r, c] = pose.cell;
  const x = c * px + px / 2, y = r * px + px / 2;
  const radius = Math.max(3, px * 0.5);
  ctx.fillStyle = COLOURS.robot;
  ctx.beginPath();
  ctx.arc(x, y, radius, 0, 2 * Math.PI);
  ctx.fill();
  ctx.strokeStyle = COLOURS.heading;
  ctx.lineWidth = Math.max(1.5, px / 5);
  ctx.beginPath();
  ctx.moveTo(x, y);
  ctx.lineTo(x + Math.cos(pose.yaw) * radius, y - Math.sin(pose.yaw) * radius);
  ctx.stroke();
}

function isDoorway(map, [r, c]) {
  return map.doorway_cells.some(([dr, dc]) => dr === r && dc === c);
}

function straightRun(a, b) {
  if (a[0] !== b[0] && a[1] !== b[1]) return [a];
  const dr = Math.sign(b[0] - a[0]), dc = Math.sign(b[1] - a[1]);
  const n = Math.max(Math.abs(b[0] - a[0]), Math.abs(b[1] - a[1]));
  return Array.from({ length: n + 1 }, (_, i) => [a[0] + dr * i, a[1] + dc * i]);
}

function cellAt(event) {
  const g = geometry();
  if (!g) return null;
  const rect = g.canvas.getBoundingClientRect();
  const c = Math.floor((event.clientX - rect.left) / g.px);
  const r = Math.floor((event.clientY - rect.top) / g.px);
  if (r < 0 || c < 0 || r >= g.map.rows || c >= g.map.cols) return null;
  return [r, c];
}

// -- tools -----------------------------------------------------------------------------------
const HINTS = {
  null: "Pick a tool, then click the map. Doorways light up in threshold mode.",
  doorway: "Click a highlighted doorway cell to lay a raised threshold across it, or place it on the next doorway of the route.",
  cable: "Click the first cell of a straight run, then the last one (up to 10 cells).",
  cable2: "Now click the last cell of the run (same row or column).",
};

function setTool(tool) {
  ui.tool = tool;
  ui.cableStart = null;
  $("tool-doorway").setAttribute("aria-checked", String(tool === "doorway"));
  $("tool-cable").setAttribute("aria-checked", String(tool === "cable"));
  $("tool-hint").textContent = HINTS[tool];
  $("auto-place").disabled = !(tool && active(ui.snap));
  $("cancel-tool").disabled = !tool;
  drawMap();
}

async function placeAnomaly(body) {
  const out = await act(
    () => api("POST", "/api/runs/current/anomalies", body),
    (placed) => `placed ${placed.type}: ${placed.reason}`,
  );
  if (out) setTool(null);
  return out;
}

async function onCanvasClick(event) {
  const cell = cellAt(event);
  if (!cell || !ui.tool) return;
  if (ui.tool === "doorway") {
    await placeAnomaly({ type: "doorway", cell });
  } else if (ui.tool === "cable") {
    if (!ui.cableStart) {
      ui.cableStart = cell;
      $("tool-hint").textContent = HINTS.cable2;
      drawMap();
    } else {
      const start = ui.cableStart;
      ui.cableStart = null;
      const out = await placeAnomaly({ type: "cable", start, end: cell });
      if (!out) $("tool-hint").textContent = HINTS.cable;
    }
  }
}

function showSolution() {
  const row = ui.fmea.find((r) => r.cause === $("cause-select").value);
  $("cause-solution").textContent = row
    ? `${row.abnormal_skill} / ${row.affected_subsystem} → ${row.solution.kind === "bt" ? `tree ${row.solution.tree}` : `manual: ${row.solution.message}`}`
    : "";
}

function runRequest() {
  const speed = $("speed-select").value;
  return {
    map: $("map-select").value,
    seed: 0,
    pipeline: $("pipeline").checked,
    replan: $("replan").checked,
    speed: speed === "max" ? "max" : Number(speed),
  };
}

// -- wiring ----------------------------------------------------------------------------------
function wire() {
  $("start").addEventListener("click", async () => {
    const req = runRequest();
    const run = await act(() => api("POST", "/api/runs", req), (r) => `run ${r.id} started`);
    if (run) {
      ui.mapName = run.map_name;
      $("log").replaceChildren();
    }
  });
  $("pause").addEventListener("click", () => act(() => api("POST", "/api/runs/current/pause")).then((s) => s && render(s)));
  $("resume").addEventListener("click", () => act(() => api("POST", "/api/runs/current/resume")).then((s) => s && render(s)));
  $("stop").addEventListener("click", () => act(() => api("POST", "/api/runs/current/stop")).then((s) => s && render(s)));
  $("speed-select").addEventListener("change", () => {
    if (!active(ui.snap)) return;
    const v = $("speed-select").value;
    act(() => api("PUT", "/api/runs/current/speed", { speed: v === "max" ? "max" : Number(v) }));
  });
  $("map-select").addEventListener("change", () => {
    if (!active(ui.snap)) {
      ui.mapName = $("map-select").value;
      drawMap();
    }
  });
  $("tool-doorway").addEventListener("click", () => setTool(ui.tool === "doorway" ? null : "doorway"));
  $("tool-cable").addEventListener("click", () => setTool(ui.tool === "cable" ? null : "cable"));
  $("cancel-tool").addEventListener("click", () => setTool(null));
  $("auto-place").addEventListener("click", () => ui.tool && placeAnomaly({ type: ui.tool }));
  $("flip").addEventListener("click", () => placeAnomaly({ type: "flip" }));
  $("inject").addEventListener("click", () => {
    const cause = $("cause-select").value;
    act(() => api("POST", "/api/runs/current/detections", { cause }), `injected ${words(cause)}`);
  });
  $("cause-select").addEventListener("change", showSolution);
  $("ack").addEventListener("click", async () => {
    const id = $("banner").dataset.id;
    const out = await act(() => api("POST", `/api/interventions/${id}/ack`), "acknowledged: the run continues");
    if (out) $("banner").hidden = true;
  });
  const canvas = $("map-canvas");
  canvas.addEventListener("click", onCanvasClick);
  canvas.addEventListener("mousemove", (e) => {
    const cell = cellAt(e);
    const key = cell ? cell.join(",") : "";
    if (key !== (ui.hover ? ui.hover.join(",") : "")) {
      ui.hover = cell;
      if (ui.tool) drawMap();
    }
  });
  canvas.addEventListener("mouseleave", () => { ui.hover = null; if (ui.tool) drawMap(); });
  document.addEventListener("keydown", (e) => { if (e.key === "Escape") setTool(null); });
}

wire();
boot().catch((err) => toast(`could not load the dashboard: ${err.message}`));
