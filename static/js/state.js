// What the server told the page last, shared by every module through this import. A new
// snapshot (or another map picked while idle) is announced to the subscribers, which redraw
// their part of the page from the store.

export const store = {
  maps: new Map(), // name -> MapInfo from /api/maps
  fmea: [], // FMEA rows from /api/fmea
  kinds: [], // anomaly kinds from /api/anomaly-kinds: how each is placed and drawn
  snap: null, // latest RunSnapshot, or null while the server has no run
  mapName: null, // the map drawn on the canvas
};

const listeners = [];

export function subscribe(fn) {
  listeners.push(fn);
}

function notify(previous) {
  for (const fn of listeners) fn(store.snap, previous);
}

export function setSnapshot(snap) {
  const previous = store.snap;
  store.snap = snap;
  if (snap && snap.map_name !== store.mapName && store.maps.has(snap.map_name)) {
    store.mapName = snap.map_name;
  }
  notify(previous);
}

export function showMap(name) {
  store.mapName = name;
  notify(store.snap);
}

export const currentMap = () => store.maps.get(store.mapName) ?? null;

// A run that can still take commands (pause, anomalies, detections).
export const isActive = (snap) =>
  Boolean(snap && ["cleaning", "paused", "returning", "error"].includes(snap.state));
