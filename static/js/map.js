// The 2D map canvas: floor, cleaned cells, route ahead, anomalies and the robot, drawn from the
// store. The anomaly tools draw their previews through setOverlay and read clicks through
// cellAt; this module knows nothing of tools.
import { $ } from "./dom.js";
import { currentMap, store } from "./state.js";

const COLOURS = {
  wall: "#334155", floor: "#e2e8f0", unreachable: "#94a3b8", clean: "#7dc4f0",
  route: "#2563eb", robot: "#0f172a", heading: "#facc15", dock: "#15803d", halo: "#f8fafc",
  // An anomaly whose kind /api/anomaly-kinds does not list (yet): still drawn, in magenta.
  unknownAnomaly: "#c026d3",
  // A cell the pipeline sensed as blocked and took out of its own map.
  blocked: "#b91c1c",
};

// overlay.under(paint, map) draws above the floor and cleaned cells, overlay.over(paint, map)
// above the route and the anomalies; paint(r, c, colour, inset, alpha) fills one cell,
// paint.anomaly(cells, colour, alpha) draws cells as a placed anomaly looks, and paint.px is a
// cell's side in CSS pixels.
let overlay = { under() {}, over() {} };

export function setOverlay(layers) {
  overlay = { under() {}, over() {}, ...layers };
}

// Whole pixels per cell, as many as the box's width allows; the canvas is then sized to the
// cells exactly (CSS and backing store alike), so a cell is square on screen and a click's
// position divides into cells without drift.
function geometry() {
  const map = currentMap();
  if (!map) return null;
  const width = $("map-box").clientWidth || 360;
  const px = Math.max(3, Math.floor(width / map.cols));
  return { map, canvas: $("map-canvas"), px, w: px * map.cols, h: px * map.rows };
}

export function drawMap() {
  const g = geometry();
  if (!g) return;
  const { map, canvas, px } = g;
  const dpr = window.devicePixelRatio || 1;
  if (canvas.width !== Math.round(g.w * dpr) || canvas.height !== Math.round(g.h * dpr)) {
    canvas.width = Math.round(g.w * dpr);
    canvas.height = Math.round(g.h * dpr);
  }
  canvas.style.width = `${g.w}px`;
  canvas.style.height = `${g.h}px`;
  const ctx = canvas.getContext("2d");
  ctx.setTransform(dpr, 0, 0, dpr, 0, 0);
  ctx.fillStyle = COLOURS.wall;
  ctx.fillRect(0, 0, g.w, g.h);
  const paint = (r, c, colour, inset = 0, alpha = 1) => {
    ctx.globalAlpha = alpha;
    ctx.fillStyle = colour;
    ctx.fillRect(c * px + inset, r * px + inset, px - 2 * inset, px - 2 * inset);
    ctx.globalAlpha = 1;
  };
  paint.px = px;
  paint.anomaly = (cells, colour, alpha = 1) => drawAnomaly(ctx, cells, colour, px, alpha);
  map.grid.forEach((line, r) => {
    for (let c = 0; c < line.length; c++) {
      if (line[c] === ".") paint(r, c, COLOURS.floor);
      else if (line[c] === "x") paint(r, c, COLOURS.unreachable);
    }
  });
  const snap = store.snap && store.snap.map_name === map.name ? store.snap : null;
  if (snap) for (const [r, c] of snap.cleaned) paint(r, c, COLOURS.clean);
  overlay.under(paint, map);
  paint(map.dock[0], map.dock[1], COLOURS.dock, Math.max(1, px / 5));
  if (snap && snap.route_ahead.length > 1) drawRoute(ctx, snap.route_ahead, px);
  if (snap) {
    const colours = new Map(store.kinds.map((k) => [k.name, k.colour]));
    for (const a of snap.anomalies) drawAnomaly(ctx, a.cells, colours.get(a.type) ?? COLOURS.unknownAnomaly, px);
  }
  if (snap) for (const cell of snap.blocked_cells || []) drawBlocked(ctx, cell, px);
  overlay.over(paint, map);
  if (snap) drawRobot(ctx, snap.pose, px);
}

// A cross over a cell the robot's own map now holds as blocked (reported as not cleanable).
function drawBlocked(ctx, [r, c], px) {
  const inset = Math.max(1, px / 6);
  ctx.save();
  ctx.strokeStyle = COLOURS.blocked;
  ctx.lineWidth = Math.max(1.5, px / 6);
  ctx.beginPath();
  ctx.moveTo(c * px + inset, r * px + inset);
  ctx.lineTo((c + 1) * px - inset, (r + 1) * px - inset);
  ctx.moveTo((c + 1) * px - inset, r * px + inset);
  ctx.lineTo(c * px + inset, (r + 1) * px - inset);
  ctx.stroke();
  ctx.restore();
}

function drawRoute(ctx, route, px) {
  ctx.strokeStyle = COLOURS.route;
  ctx.lineWidth = Math.max(1.5, px / 4);
  ctx.lineJoin = "round";
  ctx.beginPath();
  route.forEach(([r, c], i) => {
    const x = c * px + px / 2, y = r * px + px / 2;
    if (i === 0) ctx.moveTo(x, y); else ctx.lineTo(x, y);
  });
  ctx.stroke();
}

// A thick stroke through the cell centres, as the thing lies on the floor (a cable along its
// run, a threshold across its doorway), with a light halo so a dark colour still shows against
// the walls. Cells that are not neighbours start a new stroke; a lone cell is a dot (a stroke
// of zero length draws nothing).
function drawAnomaly(ctx, cells, colour, px, alpha = 1) {
  const pieces = [];
  cells.forEach((cell, i) => {
    const prev = cells[i - 1];
    const joined = prev && Math.abs(prev[0] - cell[0]) + Math.abs(prev[1] - cell[1]) === 1;
    if (joined) pieces.at(-1).push(cell);
    else pieces.push([cell]);
  });
  const centre = ([r, c]) => [c * px + px / 2, r * px + px / 2];
  const width = Math.max(3, px * 0.45);
  ctx.save();
  ctx.globalAlpha = alpha;
  ctx.lineCap = "round";
  ctx.lineJoin = "round";
  for (const [halo, colourOf] of [[3, COLOURS.halo], [0, colour]]) {
    ctx.strokeStyle = ctx.fillStyle = colourOf;
    ctx.lineWidth = width + halo;
    for (const piece of pieces) {
      ctx.beginPath();
      if (piece.length === 1) {
        const [x, y] = centre(piece[0]);
        ctx.arc(x, y, Math.max(width / 2, px * 0.35) + halo / 2, 0, 2 * Math.PI);
        ctx.fill();
      } else {
        piece.forEach((cell, i) => (i === 0 ? ctx.moveTo(...centre(cell)) : ctx.lineTo(...centre(cell))));
        ctx.stroke();
      }
    }
  }
  ctx.restore();
}

function drawRobot(ctx, pose, px) {
  // Drawn at its cell's centre: the canvas is in cells (row 0 at the top), not world metres.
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

// The [row, col] under a mouse event, or null off the map.
export function cellAt(event) {
  const g = geometry();
  if (!g) return null;
  const rect = g.canvas.getBoundingClientRect();
  const c = Math.floor((event.clientX - rect.left) / g.px);
  const r = Math.floor((event.clientY - rect.top) / g.px);
  if (r < 0 || c < 0 || r >= g.map.rows || c >= g.map.cols) return null;
  return [r, c];
}
