// The run card's controls: map, speed, pipeline, replan and detection toggles, start / pause / resume /
// stop, each enabled only when the server would accept it.
import { api } from "./api.js";
import { $, el } from "./dom.js";
import { words } from "./format.js";
import { clearLog } from "./log.js";
import { isActive, setSnapshot, showMap, store } from "./state.js";
import { act } from "./toast.js";

const speedValue = (v) => (v === "max" ? "max" : Number(v));

function runRequest() {
  return {
    map: $("map-select").value,
    seed: 0,
    pipeline: $("pipeline").checked,
    replan: $("replan").checked,
    detection: $("sensed").checked ? "detectors" : "oracle",
    speed: speedValue($("speed-select").value),
  };
}

// A command that answers the snapshot after it: shown at once, not at the next broadcast.
const command = (path) => () => act(() => api("POST", path)).then((snap) => snap && setSnapshot(snap));

export function buildRun(maps, defaultMap) {
  const select = $("map-select");
  select.replaceChildren(
    ...maps.map((m) => el("option", { value: m.name, textContent: `${words(m.name)} (${m.reachable_cells} cells)` })),
  );
  select.value = defaultMap;
  select.addEventListener("change", () => {
    if (!isActive(store.snap)) showMap(select.value);
  });
  $("start").addEventListener("click", async () => {
    const run = await act(() => api("POST", "/api/runs", runRequest()), (r) => `run ${r.id} started`);
    if (run) {
      showMap(run.map_name);
      clearLog();
    }
  });
  $("pause").addEventListener("click", command("/api/runs/current/pause"));
  $("resume").addEventListener("click", command("/api/runs/current/resume"));
  $("stop").addEventListener("click", command("/api/runs/current/stop"));
  $("speed-select").addEventListener("change", () => {
    if (!isActive(store.snap)) return;
    act(() => api("PUT", "/api/runs/current/speed", { speed: speedValue($("speed-select").value) }));
  });
}

export function renderRun(snap) {
  const running = isActive(snap);
  $("pause").disabled = !(running && snap.state !== "paused");
  $("resume").disabled = !(snap && snap.state === "paused");
  $("stop").disabled = !running;
  $("start").textContent = running ? "Restart" : "Start";
  const speed = $("speed-select");
  if (snap && snap.speed !== undefined && document.activeElement !== speed) {
    speed.value = String(snap.speed === "max" ? "max" : Math.round(snap.speed));
  }
}
