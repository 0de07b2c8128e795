// The red banner of the most severe pending manual intervention ("Place robot upright"), the
// others that wait after it, and its Acknowledge button.
import { api } from "./api.js";
import { $ } from "./dom.js";
import { clock, words } from "./format.js";
import { act } from "./toast.js";

export function renderBanner(snap) {
  const pending = snap ? snap.pending_interventions.filter((i) => !i.acknowledged) : [];
  const banner = $("banner");
  if (!pending.length) {
    banner.hidden = true;
    return;
  }
  const first = pending[0];
  $("banner-title").textContent = first.message;
  // The list comes most severe first: the banner answers that one and says what else waits,
  // so acknowledging it never hides another request.
  const others = pending.slice(1).map((i) => i.message);
  $("banner-detail").textContent =
    `cause: ${words(first.cause)} · since ${clock(first.since)} sim` +
    ` (${new Date(first.since_wall * 1000).toLocaleTimeString()})` +
    (others.length ? ` · ${others.length} more waiting: ${others.join("; ")}` : "");
  banner.dataset.id = String(first.id);
  banner.hidden = false;
}

export function wireBanner() {
  $("ack").addEventListener("click", async () => {
    const id = $("banner").dataset.id;
    const out = await act(() => api("POST", `/api/interventions/${id}/ack`), "acknowledged: the run continues");
    if (out) $("banner").hidden = true;
  });
}
