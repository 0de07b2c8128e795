// What the run is doing, at a glance: the state pill and figures of the top bar, the coverage
// bar and counts of the run card.
import { $ } from "./dom.js";
import { clock, words } from "./format.js";
import { store } from "./state.js";

// Only these details recolour the pill; any other detail is free text (why a run stopped).
const DETAIL_STATES = ["recovering", "awaiting_intervention"];

export function renderStatus(snap) {
  const label = snap ? (DETAIL_STATES.includes(snap.detail) ? snap.detail : snap.state) : "idle";
  const pill = $("state");
  pill.dataset.state = label;
  pill.textContent = snap ? words(label) : "no run";
  const why = snap && snap.detail && !DETAIL_STATES.includes(snap.detail) ? snap.detail : "";
  $("top-detail").textContent = why;
  pill.title = why;
  $("top-map").textContent = words(store.mapName || "–");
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
  // With cells reported blocked, both figures: of the whole floor, and of what stayed cleanable.
  const blocked = snap && snap.blocked_cells ? snap.blocked_cells.length : 0;
  $("cleanable-stat").hidden = !blocked;
  $("cleanable").textContent = blocked
    ? `${(100 * snap.cleanable_coverage).toFixed(1)}% (${blocked} blocked)`
    : "–";
  $("recoveries").textContent = snap ? String(snap.recoveries_total ?? snap.recoveries.length) : "0";
}

export function renderConnection(ok) {
  const badge = $("conn");
  badge.dataset.ok = String(ok);
  badge.textContent = ok ? "live" : "offline";
}
