// The live event stream (WS /api/events). It reconnects with a doubling back-off (0.5-8 s) so
// a restarted server is picked up again without a reload. A browser cannot set headers on a
// websocket, so the API token (when the server wants one) goes as the `token` query parameter.
import { apiToken } from "./api.js";

const MIN_BACKOFF_MS = 500;
const MAX_BACKOFF_MS = 8000;

// onEvent(message) gets every parsed message; onStatus(connected) each open and close.
export function connectEvents({ onEvent, onStatus }) {
  let backoff = MIN_BACKOFF_MS;
  const open = () => {
    const proto = location.protocol === "https:" ? "wss" : "ws";
    const token = apiToken();
    const query = token ? `?token=${encodeURIComponent(token)}` : "";
    const ws = new WebSocket(`${proto}://${location.host}/api/events${query}`);
    ws.onopen = () => {
      backoff = MIN_BACKOFF_MS;
      onStatus(true);
    };
    ws.onclose = () => {
      onStatus(false);
      setTimeout(open, backoff);
      backoff = Math.min(backoff * 2, MAX_BACKOFF_MS);
    };
    ws.onmessage = (msg) => onEvent(JSON.parse(msg.data));
  };
  open();
}
