// The fake-detection picker: an FMEA cause entered where a detector's output would be. It lists
// the table's causes, a custom cause of the operator's own included (only this picker fires
// those), and follows the table as it is edited.
import { api } from "./api.js";
import { $, el } from "./dom.js";
import { solutionText } from "./fmea.js";
import { words } from "./format.js";
import { isActive, store } from "./state.js";
import { act } from "./toast.js";

function showSolution() {
  const row = store.fmea.find((r) => r.cause === $("cause-select").value);
  $("cause-solution").textContent = row
    ? `${row.abnormal_skill} / ${row.affected_subsystem} → ${solutionText(row.solution)}`
    : "";
}

export function showCauses(fmea) {
  const select = $("cause-select");
  const chosen = select.value;
  select.replaceChildren(...fmea.map((row) => el("option", { value: row.cause, textContent: words(row.cause) })));
  if (fmea.some((r) => r.cause === chosen)) select.value = chosen;
  showSolution();
}

export function buildDetection(fmea) {
  const select = $("cause-select");
  showCauses(fmea);
  select.addEventListener("change", showSolution);
  $("inject").addEventListener("click", () => {
    const cause = select.value;
    act(() => api("POST", "/api/runs/current/detections", { cause }), `injected ${words(cause)}`);
  });
}

export function renderDetection(snap) {
  $("inject").disabled = !isActive(snap);
}
