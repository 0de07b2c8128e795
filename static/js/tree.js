// The behaviour tree card: the active tree's nodes with live statuses, polled while a run
// exists (the snapshot carries statuses but not the tree's shape).
import { api } from "./api.js";
import { $, el } from "./dom.js";
import { store, subscribe } from "./state.js";

const POLL_MS = 400;
const INDENT_PX = 14;

let lastKey = "";

function draw(tree) {
  $("tree-name").textContent = tree.tree;
  const list = $("tree");
  if (!tree.nodes.length) {
    list.replaceChildren(el("li", { className: "tree-empty", textContent: "no tree is ticking" }));
    return;
  }
  const depth = new Map();
  list.replaceChildren(
    ...tree.nodes.map((node) => {
      const d = node.parent === null ? 0 : (depth.get(node.parent) ?? 0) + 1;
      depth.set(node.id, d);
      return el(
        "li",
        { dataset: { status: node.status }, style: { paddingLeft: `${d * INDENT_PX}px` }, title: `${node.type}: ${node.status}` },
        el("span", { className: "dot" }),
        el("span", { textContent: node.name }),
        el("span", { className: "type", textContent: node.type }),
      );
    }),
  );
}

async function refresh() {
  if (!store.snap || document.hidden) return;
  let tree;
  try {
    tree = await api("GET", "/api/runs/current/tree");
  } catch {
    return; // the next poll asks again
  }
  const key = JSON.stringify(tree);
  if (key === lastKey) return;
  lastKey = key;
  draw(tree);
}

export function startTree() {
  // A new run redraws even when its first tree happens to look like the last run's.
  subscribe((snap, previous) => {
    if (!previous || !snap || previous.id !== snap.id) lastKey = "";
  });
  setInterval(refresh, POLL_MS);
}
