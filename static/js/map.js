// The 2D map canvas: floor, cleaned cells, route ahead, anomalies and the robot, drawn from the
// store. The anomaly tools draw their previews through setOverlay and read clicks through
// cellAt; this module knows nothing of tools.
import { $ } from "./dom.js";
import { currentMap, store } from "./state.js";

export const COLOURS = {
  wall: "#334155", floor: "#e2e8f0", unreachable: "#94a3b8", clean: "#7dc4f0",
  route: "#2563eb", anomaly: "#ea580c", robot: "#0f172a", heading: "#facc15", dock: "#15803d",
};

// overlay.under(paint) draws above the floor and cleaned cells, overlay.over(paint) above the
// route and the anomalies; paint(r, c, colour, inset) fills one cell.
let overlay = { under() {}, over() {} };

export function setOverlay(layers) {
  overlay = { under() {}, over() {}, ...layers };
}

function geometry() {
  const map = currentMap();
  const canvas = $("map-canvas");
  if (!map) return null;
  const width = canvas.clientWidth || 360;
  const px = Math.max(3, Math.floor(width / map.cols));
  return { map, canvas, px, w: px * map.cols, h: px * map.rows };
}

export function drawMap() {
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
  const paint = (r, c, colour, inset = 0) => {
    ctx.fillStyle = colour;
    ctx.fillRect(c * px + inset, r * px + inset, px - 2 * inset, px - 2 * inset);
  };
  paint.px = px;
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
    for (const a of snap.anomalies) {
      for (const [r, c] of a.cells) paint(r, c, COLOURS.anomaly, Math.max(1, px / 4));
    }
  }
  overlay.over(paint, map);
  if (snap) drawRobot(ctx, snap.pose, px);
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
