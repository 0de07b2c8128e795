// The event log: one line per event of the stream, newest first, tinted with the state colour
// the event leads to (the same hues as the pill and the banner).
import { $, el } from "./dom.js";
import { solutionText } from "./fmea.js";
import { clock, words } from "./format.js";

const MAX_LINES = 300;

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
  fmea_changed: () => "returning",
};

// Which row answered a detection (as the table was then), and what became of it.
function answered(d) {
  const handling = d.handling && d.handling !== "responding" && d.handling !== "no_fmea_row" ? `, ${words(d.handling)}` : "";
  return ` → ${solutionText(d.fmea_row ? d.fmea_row.solution : null)}${handling}`;
}

function describe(event) {
  const d = event.data || {};
  switch (event.type) {
    case "state_changed": return `state ${words(d.previous)} → ${words(d.state)}${d.detail ? ` (${words(d.detail)})` : ""}`;
    case "detection": return `detected ${words(d.cause)}${d.cells && d.cells.length ? ` at ${JSON.stringify(d.cells[0])}` : ""}${answered(d)}`;
    case "fmea_changed": return `FMEA row ${words(d.cause)} ${d.change}: ${d.change === "added" ? solutionText(d.new_solution) : d.change === "removed" ? solutionText(d.old_solution) : `${solutionText(d.old_solution)} → ${solutionText(d.new_solution)}`}`;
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

export function logEvent(event) {
  const list = $("log");
  const tone = TONES[event.type];
  const line = el(
    "li",
    { dataset: { type: event.type, tone: tone ? tone(event) || "" : "" } },
    el("time", { textContent: clock(event.sim_time) }),
    el("span", { textContent: describe(event) }),
  );
  if (!tone) delete line.dataset.tone;
  list.prepend(line);
  while (list.children.length > MAX_LINES) list.lastChild.remove();
}

export function clearLog() {
  $("log").replaceChildren();
}
