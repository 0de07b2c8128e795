// The red banner of a pending manual intervention ("Place robot upright") and its
// Acknowledge button.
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
  $("banner-detail").textContent =
    `cause: ${words(first.cause)} · since ${clock(first.since)} sim` +
    ` (${new Date(first.since_wall * 1000).toLocaleTimeString()})`;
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
