// The anomaly tools: Threshold (click a doorway cell), Cable (click both ends of a straight
// run), Flip robot (a button), and "Place on route", which lets the server choose where.
import { api } from "./api.js";
import { $ } from "./dom.js";
import { isActive, store } from "./state.js";
import { act } from "./toast.js";
import { cellAt, drawMap, setOverlay } from "./map.js";

const HINTS = {
  null: "Pick a tool, then click the map. Doorways light up in threshold mode.",
  doorway: "Click a highlighted doorway cell to lay a raised threshold across it, or place it on the next doorway of the route.",
  cable: "Click the first cell of a straight run, then the last one (up to 10 cells).",
  cable2: "Now click the last cell of the run (same row or column).",
};
const COLOURS = { door: "#facc15", doorHover: "#f59e0b", pick: "#ea580c" };

let tool = null; // "doorway" | "cable" | null
let cableStart = null; // [r, c] of the first click in cable mode
let hover = null; // [r, c] under the mouse

const same = (a, b) => a[0] === b[0] && a[1] === b[1];

function straightRun(a, b) {
  if (a[0] !== b[0] && a[1] !== b[1]) return [a];
  const dr = Math.sign(b[0] - a[0]), dc = Math.sign(b[1] - a[1]);
  const n = Math.max(Math.abs(b[0] - a[0]), Math.abs(b[1] - a[1]));
  return Array.from({ length: n + 1 }, (_, i) => [a[0] + dr * i, a[1] + dc * i]);
}

function under(paint, map) {
  if (tool !== "doorway") return;
  for (const [r, c] of map.doorway_cells) paint(r, c, COLOURS.door);
  const door = hover && map.doorways.find((d) => d.cells.some((cell) => same(cell, hover)));
  if (door) for (const [r, c] of door.cells) paint(r, c, COLOURS.doorHover);
}

function over(paint) {
  if (tool !== "cable" || !cableStart) return;
  for (const [r, c] of straightRun(cableStart, hover || cableStart)) paint(r, c, COLOURS.pick, Math.max(1, paint.px / 6));
}

function setTool(next) {
  tool = next;
  cableStart = null;
  $("tool-doorway").setAttribute("aria-checked", String(tool === "doorway"));
  $("tool-cable").setAttribute("aria-checked", String(tool === "cable"));
  $("tool-hint").textContent = HINTS[tool];
  $("auto-place").disabled = !(tool && isActive(store.snap));
  $("cancel-tool").disabled = !tool;
  drawMap();
}

async function place(body) {
  const out = await act(
    () => api("POST", "/api/runs/current/anomalies", body),
    (placed) => `placed ${placed.type}: ${placed.reason}`,
  );
  if (out) setTool(null);
  return out;
}

async function onClick(event) {
  const cell = cellAt(event);
  if (!cell || !tool) return;
  if (tool === "doorway") {
    await place({ type: "doorway", cell });
  } else if (!cableStart) {
    cableStart = cell;
    $("tool-hint").textContent = HINTS.cable2;
    drawMap();
  } else {
    const start = cableStart;
    cableStart = null;
    const out = await place({ type: "cable", start, end: cell });
    if (!out) $("tool-hint").textContent = HINTS.cable;
  }
}

function onHover(cell) {
  if ((cell ? cell.join(",") : "") === (hover ? hover.join(",") : "")) return;
  hover = cell;
  if (tool) drawMap();
}

export function buildTools() {
  setOverlay({ under, over });
  $("tool-doorway").addEventListener("click", () => setTool(tool === "doorway" ? null : "doorway"));
  $("tool-cable").addEventListener("click", () => setTool(tool === "cable" ? null : "cable"));
  $("flip").addEventListener("click", () => place({ type: "flip" }));
  $("cancel-tool").addEventListener("click", () => setTool(null));
  $("auto-place").addEventListener("click", () => tool && place({ type: tool }));
  const canvas = $("map-canvas");
  canvas.addEventListener("click", onClick);
  canvas.addEventListener("mousemove", (e) => onHover(cellAt(e)));
  canvas.addEventListener("mouseleave", () => onHover(null));
  document.addEventListener("keydown", (e) => { if (e.key === "Escape") setTool(null); });
}

export function renderTools(snap) {
  const running = isActive(snap);
  for (const id of ["tool-doorway", "tool-cable", "flip"]) $(id).disabled = !running;
  $("auto-place").disabled = !(running && tool);
  if (!running && tool) setTool(null);
}
