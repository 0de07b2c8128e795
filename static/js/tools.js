// The anomaly tools, one per kind that GET /api/anomaly-kinds lists, built from the kind's
// fields alone so that a kind added to the server's registry gets a working tool here:
//   placement "cell"          arm the tool, click one cell: POST {type, cell}
//   placement "straight_run"  arm it, click the first and the last cell: POST {type, start, end}
//   placement "none"          a button that acts at once: POST {type}
// While a tool is armed the cells its `cells_from` names light up as candidates, and "Place on
// route" (for kinds with auto_place) lets the server choose where: POST {type}.
import { api } from "./api.js";
import { cellKey, cellsFrom, sameCell, straightRun } from "./cells.js";
import { $, el } from "./dom.js";
import { cellAt, drawMap, setOverlay } from "./map.js";
import { currentMap, isActive, store } from "./state.js";
import { act } from "./toast.js";

const CANDIDATE = "#facc15"; // washed over the cells the armed tool can go on
const DIMMED = "#334155"; // washed over the free cells it cannot go on
const REFUSED = "#dc2626"; // a run preview the server would refuse (diagonal, too long)
const IDLE_HINT = "Pick a tool, then click the map: the cells it can go on light up.";

let armed = null; // the kind whose tool is armed, or null
let first = null; // [r, c]: the first click of a straight run
let hover = null; // [r, c] under the mouse

// With no cells_from the kind names no candidates, and the server alone judges a cell.
function isCandidate(kind, cell) {
  const map = currentMap();
  const cells = map && cellsFrom(kind.cells_from, map);
  return !cells || cells.has(cellKey(cell));
}

const orRoute = (kind) => (kind.auto_place ? ", or press Place on route" : "");

// How each placement is hinted, previewed and posted; kinds differ only in their fields. The
// hints stay within two lines of the narrow column, so arming a tool never moves the map
// under the mouse.
const PLACEMENTS = {
  cell: {
    hint: (kind) => `${kind.label}: click a highlighted cell${orRoute(kind)}.`,
    preview: (kind) => (hover ? { cells: [hover], ok: isCandidate(kind, hover), cell: true } : null),
    async click(kind, cell) {
      await place({ type: kind.name, cell });
    },
  },
  straight_run: {
    hint: (kind) =>
      first
        ? `${kind.label}: now click the last cell, in the same row or column (up to ${kind.max_cells} cells).`
        : `${kind.label}: click the first cell of a straight run of up to ${kind.max_cells}${orRoute(kind)}.`,
    preview(kind) {
      if (!first) return hover ? { cells: [hover], ok: isCandidate(kind, hover) } : null;
      const run = straightRun(first, hover || first);
      if (!run) return { cells: [first, hover], ok: false };
      return { cells: run, ok: run.length <= kind.max_cells && run.every((cell) => isCandidate(kind, cell)) };
    },
    async click(kind, cell) {
      if (!first) {
        first = cell;
        showHint();
        drawMap();
        return;
      }
      const start = first;
      first = null;
      if (!(await place({ type: kind.name, start, end: cell }))) showHint();
    },
  },
};

function showHint() {
  $("tool-hint").textContent = armed ? PLACEMENTS[armed.placement].hint(armed) : IDLE_HINT;
}

// The candidates light up and the other free cells are dimmed, so a few doorway cells stand
// out, and a whole floor of candidates still shows what is cleaned.
function under(paint, map) {
  const cells = armed && cellsFrom(armed.cells_from, map);
  if (!cells) return;
  map.grid.forEach((line, r) => {
    for (let c = 0; c < line.length; c++) {
      if (line[c] === "#") continue;
      if (cells.has(cellKey([r, c]))) paint(r, c, CANDIDATE, 0, 0.4);
      else paint(r, c, DIMMED, 0, 0.55);
    }
  });
}

// What a click would place, half transparent, in red when the server would refuse it: a run
// as the placed anomaly will look, a single cell as the cell (the server may cover more, e.g.
// the whole doorway that holds it).
function over(paint) {
  const preview = armed && PLACEMENTS[armed.placement].preview(armed);
  if (!preview) return;
  const colour = preview.ok ? armed.colour : REFUSED;
  if (preview.cell) for (const [r, c] of preview.cells) paint(r, c, colour, Math.max(1, paint.px / 8), 0.75);
  else paint.anomaly(preview.cells, colour, 0.6);
}

function arm(kind) {
  armed = kind;
  first = null;
  for (const button of $("tools").querySelectorAll("[role=radio]")) {
    button.setAttribute("aria-checked", String(Boolean(kind) && button.dataset.kind === kind.name));
  }
  $("auto-place").disabled = !(kind && kind.auto_place && isActive(store.snap));
  $("cancel-tool").disabled = !kind;
  showHint();
  drawMap();
}

async function place(body) {
  const out = await act(
    () => api("POST", "/api/runs/current/anomalies", body),
    (placed) => `placed ${placed.type}: ${placed.reason}`,
  );
  if (out) arm(null);
  return out;
}

function toolButton(kind) {
  const button = el(
    "button",
    { className: "seg", id: `tool-${kind.name}`, title: kind.description, dataset: { kind: kind.name } },
    el("i", { className: "sw", style: { background: kind.colour } }),
    kind.label,
  );
  if (kind.placement === "none") {
    button.classList.add("seg-action");
    button.addEventListener("click", () => place({ type: kind.name }));
  } else if (kind.placement in PLACEMENTS) {
    button.setAttribute("role", "radio");
    button.setAttribute("aria-checked", "false");
    button.addEventListener("click", () => arm(armed === kind ? null : kind));
  } else {
    // A placement this page does not know yet: shown, so the kind is not silently missing.
    button.dataset.unsupported = kind.placement;
    button.title = `${kind.description} (placement "${kind.placement}" is not supported here)`;
  }
  return button;
}

function legendEntry(kind) {
  return el("span", {}, el("i", { className: "sw", style: { background: kind.colour } }), kind.label.toLowerCase());
}

export function buildTools(kinds) {
  $("tools").replaceChildren(...kinds.map(toolButton));
  $("legend").append(...kinds.filter((k) => k.placement !== "none").map(legendEntry));
  setOverlay({ under, over });
  showHint();
  $("cancel-tool").addEventListener("click", () => arm(null));
  $("auto-place").addEventListener("click", () => armed && armed.auto_place && place({ type: armed.name }));
  const canvas = $("map-canvas");
  canvas.addEventListener("click", (event) => {
    const cell = cellAt(event);
    if (cell && armed) PLACEMENTS[armed.placement].click(armed, cell);
  });
  canvas.addEventListener("mousemove", (event) => onHover(cellAt(event)));
  canvas.addEventListener("mouseleave", () => onHover(null));
  document.addEventListener("keydown", (event) => { if (event.key === "Escape" && armed) arm(null); });
}

function onHover(cell) {
  if (sameCell(cell, hover) || (!cell && !hover)) return;
  hover = cell;
  if (armed) drawMap();
}

export function renderTools(snap) {
  const running = isActive(snap);
  for (const button of $("tools").children) button.disabled = !running || "unsupported" in button.dataset;
  $("auto-place").disabled = !(running && armed && armed.auto_place);
  if (!running && armed) arm(null);
}
