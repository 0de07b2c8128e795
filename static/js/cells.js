// Cell arithmetic of the map: cells are [row, col] pairs, row 0 at the top.

export const sameCell = (a, b) => Boolean(a && b) && a[0] === b[0] && a[1] === b[1];

export const cellKey = ([r, c]) => `${r},${c}`;

// The cells of the straight run from a to b, both included; null when a and b share no row or
// column.
export function straightRun(a, b) {
  if (a[0] !== b[0] && a[1] !== b[1]) return null;
  const dr = Math.sign(b[0] - a[0]), dc = Math.sign(b[1] - a[1]);
  const n = Math.max(Math.abs(b[0] - a[0]), Math.abs(b[1] - a[1]));
  return Array.from({ length: n + 1 }, (_, i) => [a[0] + dr * i, a[1] + dc * i]);
}

// The cells an anomaly kind's `cells_from` names on a map, as a set of cellKey strings:
// "reachable" is the grid's reachable floor ("." in /api/maps' grid text); any other name is
// a list of cells the map info carries under that name (e.g. "doorway_cells"); null names
// none, and answers null. Cached: maps do not change while the page is open.
const cache = new Map();
export function cellsFrom(source, map) {
  if (!source) return null;
  const key = `${map.name}\n${source}`;
  if (!cache.has(key)) {
    const cells = new Set();
    if (source === "reachable") {
      map.grid.forEach((line, r) => {
        for (let c = 0; c < line.length; c++) if (line[c] === ".") cells.add(cellKey([r, c]));
      });
    } else {
      for (const cell of map[source] || []) cells.add(cellKey(cell));
    }
    cache.set(key, cells);
  }
  return cache.get(key);
}
