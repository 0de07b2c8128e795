// Dashboard of the vacuum recovery lab: loads what the page needs from the REST API, then
// keeps it live from the event stream (WS /api/events). Plain ES modules, no build step and
// no outside assets; the 3D view is viser's own page in an iframe.
import { api, apiToken, askToken } from "./api.js";
import { renderBanner, wireBanner } from "./banner.js";
import { buildDetection, renderDetection, showCauses } from "./detection.js";
import { connectEvents } from "./events.js";
import { buildFmea, onFmeaRows, reloadFmea } from "./fmea.js";
import { logEvent } from "./log.js";
import { drawMap } from "./map.js";
import { buildResults } from "./results.js";
import { buildRun, renderRun } from "./run.js";
import { setSnapshot, store, subscribe } from "./state.js";
import { renderConnection, renderStatus } from "./status.js";
import { buildTools, renderTools } from "./tools.js";
import { toast } from "./toast.js";
import { startTree } from "./tree.js";
import { showViewer } from "./viewer.js";

// The browser test reads the store (route, grid, state) to aim its clicks.
window.dashboard = store;

function onEvent(event) {
  if (event.type === "snapshot" || event.type === "hello") {
    if (event.data) setSnapshot(event.data);
  } else if (event.type !== "dropped") {
    logEvent(event);
    if (event.type === "fmea_changed") reloadFmea();
  }
}

async function boot() {
  // Health needs no token and says whether the rest does: ask for it before the first refusal.
  const health = await api("GET", "/api/health");
  if (health.auth && !apiToken()) askToken();
  const [maps, fmea, kinds] = await Promise.all([
    api("GET", "/api/maps"), api("GET", "/api/fmea"), api("GET", "/api/anomaly-kinds"),
  ]);
  for (const m of maps) store.maps.set(m.name, m);
  store.mapName = health.map;
  store.fmea = fmea;
  store.kinds = kinds;
  buildRun(maps, health.map);
  buildDetection(fmea);
  onFmeaRows(showCauses);
  await buildFmea(fmea);
  buildTools(kinds);
  wireBanner();
  showViewer(health.viser_port, health.viser_loopback);
  for (const render of [renderStatus, renderRun, renderTools, renderDetection, renderBanner, drawMap]) {
    subscribe(render);
  }
  // Health names the current run, if any: asking /api/runs/current without one answers 409,
  // which the browser logs as a failed request on every first visit.
  setSnapshot(health.run_id ? await api("GET", "/api/runs/current") : null);
  connectEvents({ onEvent, onStatus: renderConnection });
  startTree();
  buildResults();
  window.addEventListener("resize", drawMap);
}

boot().catch((err) => toast(`could not load the dashboard: ${err.message}`));
