// How times and identifiers read on the page.

export function clock(seconds) {
  const s = Math.max(0, Math.floor(seconds || 0));
  return `${Math.floor(s / 60)}:${String(s % 60).padStart(2, "0")}`;
}

export const words = (s) => String(s || "").replaceAll("_", " ");
