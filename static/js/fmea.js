// The FMEA table, edited live: each row's solution is one of the recovery trees the server
// knows (GET /api/recovery-trees) or a manual message to the person; Save sends
// PATCH /api/fmea/{cause}, and the live run answers its next detection of that cause with it.
// An fmea_changed event (another tab, a PUT) reloads the table; rows being edited stay as they
// are unless the server changed them.
import { api } from "./api.js";
import { $, el } from "./dom.js";
import { words } from "./format.js";
import { store } from "./state.js";
import { act } from "./toast.js";

const MANUAL = "manual";

let trees = []; // [{name, responder}] from /api/recovery-trees
const shown = new Map(); // cause -> { key, line, dirty() }
const listeners = [];

// fn(rows) after every change of store.fmea (the fake-detection picker lists the causes).
export function onFmeaRows(fn) {
  listeners.push(fn);
}

export function solutionText(solution) {
  if (!solution) return "no FMEA row";
  return solution.kind === "bt" ? `tree ${solution.tree}` : `manual "${solution.message}"`;
}

function treeOptions(current) {
  const names = trees.map((t) => t.name);
  // A tree the server no longer lists stays choosable for the row that names it.
  const all = current && !names.includes(current) ? [...trees, { name: current, responder: false }] : trees;
  return all.map((t) =>
    el("option", { value: t.name, textContent: t.responder ? t.name : `${t.name} (no responder)` }),
  );
}

function rowLine(row) {
  const tree = row.solution.kind === "bt" ? row.solution.tree : null;
  const select = el(
    "select",
    { className: "fmea-solution", ariaLabel: `solution of ${words(row.cause)}` },
    ...treeOptions(tree),
    el("option", { value: MANUAL, textContent: "manual: ask a person" }),
  );
  select.value = tree ?? MANUAL;
  const message = el("input", {
    className: "fmea-message",
    type: "text",
    value: row.solution.message ?? "",
    placeholder: "what the person is asked to do",
    maxLength: 200,
  });
  const save = el("button", { className: "btn btn-small fmea-save", textContent: "Save", disabled: true });
  const wanted = () =>
    select.value === MANUAL ? { kind: "manual", message: message.value.trim() } : { kind: "bt", tree: select.value };
  const dirty = () => solutionText(wanted()) !== solutionText(row.solution);
  const refresh = () => {
    select.title = solutionText(wanted()); // long tree names are cut off in the narrow column
    message.hidden = select.value !== MANUAL;
    save.disabled = !dirty();
  };
  select.addEventListener("change", () => {
    refresh();
    if (!message.hidden && !message.value) message.focus();
  });
  message.addEventListener("input", refresh);
  save.addEventListener("click", async () => {
    const solution = wanted();
    const path = `/api/fmea/${encodeURIComponent(row.cause)}`;
    const saved = await act(() => api("PATCH", path, { solution }), `${words(row.cause)} → ${solutionText(solution)}`);
    if (saved) setRows(store.fmea.map((r) => (r.cause === saved.cause ? saved : r)), { force: saved.cause });
  });
  refresh();
  const severity = row.severity ? `${row.severity.kind} ${row.severity.level}` : "";
  const line = el(
    "tr",
    { dataset: { cause: row.cause } },
    el("td", {
      className: "fmea-cause",
      textContent: words(row.cause),
      title: `${row.abnormal_skill} / ${row.affected_subsystem}${severity ? `, ${severity}` : ""}`,
    }),
    el("td", {}, el("div", { className: "fmea-edit" }, select, message)),
    el("td", {}, save),
  );
  return { key: JSON.stringify(row), line, dirty };
}

// Show `rows` as the table: a row is drawn again when the server's copy changed, or when it is
// `force` (just saved), and is otherwise left alone, edits in progress included.
export function setRows(rows, { force = null } = {}) {
  store.fmea = rows;
  const sameCauses = rows.length === shown.size && rows.every((r) => shown.has(r.cause));
  if (!sameCauses) shown.clear();
  for (const row of rows) {
    const old = shown.get(row.cause);
    if (!old || old.key !== JSON.stringify(row) || row.cause === force) shown.set(row.cause, rowLine(row));
  }
  $("fmea").replaceChildren(
    el("thead", {}, el("tr", {}, ...["cause", "solution", ""].map((t) => el("th", { textContent: t })))),
    el("tbody", {}, ...rows.map((r) => shown.get(r.cause).line)),
  );
  for (const fn of listeners) fn(rows);
}

export async function reloadFmea() {
  const rows = await act(() => api("GET", "/api/fmea"));
  if (rows) setRows(rows);
}

export async function buildFmea(rows) {
  trees = (await act(() => api("GET", "/api/recovery-trees"))) ?? [];
  setRows(rows);
}
