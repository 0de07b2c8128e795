// The fake-detection picker: an FMEA cause entered where a detector's output would be.
import { api } from "./api.js";
import { $, el } from "./dom.js";
import { words } from "./format.js";
import { isActive, store } from "./state.js";
import { act } from "./toast.js";

function showSolution() {
  const row = store.fmea.find((r) => r.cause === $("cause-select").value);
  $("cause-solution").textContent = row
    ? `${row.abnormal_skill} / ${row.affected_subsystem} → ${row.solution.kind === "bt" ? `tree ${row.solution.tree}` : `manual: ${row.solution.message}`}`
    : "";
}

export function buildDetection(fmea) {
  const select = $("cause-select");
  select.replaceChildren(...fmea.map((row) => el("option", { value: row.cause, textContent: words(row.cause) })));
  showSolution();
  select.addEventListener("change", showSolution);
  $("inject").addEventListener("click", () => {
    const cause = select.value;
    act(() => api("POST", "/api/runs/current/detections", { cause }), `injected ${words(cause)}`);
  });
}

export function renderDetection(snap) {
  $("inject").disabled = !isActive(snap);
}
