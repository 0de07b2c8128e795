// One-line feedback under the banner: what a command did, or why the server refused it.
import { $ } from "./dom.js";

let timer = null;

export function toast(message, kind = "warn") {
  const box = $("toast");
  box.textContent = message;
  box.dataset.kind = kind;
  box.hidden = false;
  clearTimeout(timer);
  timer = setTimeout(() => { box.hidden = true; }, kind === "ok" ? 2500 : 6000);
}

// Run a request; show its success (okMessage: text, or a function of the answer) or its error.
// Answers null on error, so a caller can tell without a try of its own.
export async function act(fn, okMessage) {
  try {
    const out = await fn();
    if (okMessage) toast(typeof okMessage === "function" ? okMessage(out) : okMessage, "ok");
    return out;
  } catch (err) {
    toast(err.message);
    return null;
  }
}
