// The viser 3D view: its own page, on its own port, in the iframe.
import { $ } from "./dom.js";

export function showViewer(port) {
  if (!port) {
    $("viser-wait").textContent = "3D view is off on this server";
    return;
  }
  const frame = $("viser");
  frame.addEventListener("load", () => { $("viser-wait").hidden = true; }, { once: true });
  frame.src = `${location.protocol}//${location.hostname}:${port}/`;
}
