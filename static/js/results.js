// The Results view: the evaluations (python -m app eval) in the server's data folder, each with
// its rows, its tables (tables.md), its summary chart and a PNG per run, and a button that runs
// a row again live in the 3D view. Files come through the API (which may want the token), so
// images are fetched as blobs rather than linked.
import { api, apiToken } from "./api.js";
import { $, el } from "./dom.js";
import { clearLog } from "./log.js";
import { showMap } from "./state.js";
import { act, toast } from "./toast.js";

const shown = new Map(); // element id -> object URL, revoked when replaced

async function fileBlob(path) {
  const token = apiToken();
  const res = await fetch(path, { headers: token ? { Authorization: `Bearer ${token}` } : {} });
  if (!res.ok) throw new Error(`${path}: ${res.status}`);
  return res.blob();
}

async function showImage(id, path) {
  const img = $(id);
  try {
    const url = URL.createObjectURL(await fileBlob(path));
    if (shown.has(id)) URL.revokeObjectURL(shown.get(id));
    shown.set(id, url);
    img.src = url;
    img.hidden = false;
  } catch (err) {
    img.hidden = true;
    toast(`could not load ${path}: ${err.message}`);
  }
}

const filesOf = (name) => `/api/evaluations/${encodeURIComponent(name)}/files`;
const stemOf = (row) => (row.scenario || "").replace(/^scenarios\//, "").replace(/\.json$/, "");
const seconds = (v) => (v === null || v === undefined ? "–" : `${Number(v).toFixed(1)}`);

function rowLine(name, row) {
  const stem = stemOf(row);
  const run = el("button", { className: "btn btn-small", textContent: "Run live", disabled: !stem });
  run.addEventListener("click", async (ev) => {
    ev.stopPropagation();
    const speed = $("speed-select").value;
    const body = { speed: speed === "max" ? "max" : Number(speed) };
    const path = `/api/evaluations/${encodeURIComponent(name)}/rows/${encodeURIComponent(stem)}/run`;
    const started = await act(() => api("POST", path, body), (r) => `run ${r.id} started: ${stem}`);
    if (started) {
      showMap(started.map_name);
      clearLog();
    }
  });
  // The button leads the row: the table scrolls sideways in the narrow card.
  const tr = el(
    "tr",
    { className: row.success ? "ok" : "failed", title: row.note || "" },
    el("td", {}, run),
    el("td", { textContent: row.map }),
    el("td", { textContent: row.mode }),
    el("td", { textContent: row.anomaly }),
    el("td", { textContent: row.success ? "yes" : row.failure_reason }),
    el("td", { textContent: seconds(row.sim_time_s) }),
    el("td", { textContent: `${(100 * (row.coverage || 0)).toFixed(1)}` }),
    el("td", { textContent: seconds(row.overhead_per_cell_s) }),
  );
  if (row.plot) tr.addEventListener("click", () => showImage("result-run-png", `${filesOf(name)}/${row.plot}`));
  return tr;
}

async function showEvaluation(name) {
  if (!name) return;
  const detail = await act(() => api("GET", `/api/evaluations/${encodeURIComponent(name)}`));
  if (!detail) return;
  const head = el(
    "tr",
    {},
    ...["", "map", "mode", "anomaly", "success", "sim s", "cov %", "s/cell"].map((t) => el("th", { textContent: t })),
  );
  $("result-rows").replaceChildren(el("thead", {}, head), el("tbody", {}, ...detail.rows.map((r) => rowLine(name, r))));
  $("result-run-png").hidden = true;
  const info = $("result-select").selectedOptions[0];
  if (info && info.dataset.summary === "true") showImage("result-summary", `${filesOf(name)}/summary.png`);
  else $("result-summary").hidden = true;
  const tables = $("result-tables");
  tables.textContent = "";
  if (info && info.dataset.tables === "true") {
    try {
      tables.textContent = await (await fileBlob(`${filesOf(name)}/tables.md`)).text();
    } catch (err) {
      tables.textContent = `tables.md: ${err.message}`;
    }
  }
}

export async function buildResults() {
  const select = $("result-select");
  const load = async () => {
    const found = await act(() => api("GET", "/api/evaluations"));
    if (!found) return;
    select.replaceChildren(
      ...found.map((e) =>
        el("option", {
          value: e.name,
          textContent: `${e.name}: ${e.succeeded}/${e.runs} ok (${e.maps.join(", ")})`,
          dataset: { tables: String(e.has_tables), summary: String(e.has_summary) },
        }),
      ),
    );
    $("result-empty").hidden = found.length > 0;
    if (found.length) await showEvaluation(select.value);
  };
  select.addEventListener("change", () => showEvaluation(select.value));
  $("result-refresh").addEventListener("click", load);
  await load();
}
