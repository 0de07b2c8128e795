// The viser 3D view: its own page, on its own port, in the iframe. Viser has no authentication,
// so it listens on the server's loopback unless the operator says otherwise; a page opened from
// another machine then says so instead of framing a connection that cannot succeed.
import { $ } from "./dom.js";

const LOOPBACK = new Set(["localhost", "127.0.0.1", "[::1]", "::1"]);

function onLoopback(hostname) {
  return LOOPBACK.has(hostname) || hostname.startsWith("127.");
}

export function showViewer(port, viserLoopback) {
  if (!port) {
    $("viser-wait").textContent = "3D view is off on this server";
    return;
  }
  if (viserLoopback && !onLoopback(location.hostname)) {
    $("viser-wait").textContent = "The 3D view listens on the server's loopback only "
      + "(VACUUM_VISER_HOST): open the dashboard on that machine, or forward viser's port "
      + `${port} to yours (ssh -L ${port}:127.0.0.1:${port}).`;
    return;
  }
  const frame = $("viser");
  frame.addEventListener("load", () => { $("viser-wait").hidden = true; }, { once: true });
  frame.src = `${location.protocol}//${location.hostname}:${port}/`;
}
