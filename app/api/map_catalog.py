"""MapCatalog: the maps a server offers, under the names clients use.

Clients name maps; they never hand the server a path to open wherever it points. A name is,
in this order: one /api/maps lists (bundled maps, the operator's default map, maps loaded
before); a bundled map's name; or, with `VACUUM_MAPS_DIR` set, a path relative to that folder
that stays inside it. The operator's own paths (`--map`,
`VACUUM_MAP`) are trusted and loaded as given.

Bundled names cannot be shadowed: a map from elsewhere whose own name is a bundled map's (a
folder `custom_house/` with a map.yaml, a file `bookstore.txt`) is listed as `<name>-2`
(`-3`, ...), and the bundled name keeps meaning the bundled map.
"""

from __future__ import annotations

import itertools
import threading
from dataclasses import dataclass, replace
from pathlib import Path, PurePosixPath

from app.maps import (
    Doorway,
    GridMap,
    MapError,
    bundled_map_names,
    find_doorways,
    load_map,
    map_under,
)
from app.quoting import quote


@dataclass(frozen=True)
class CatalogEntry:
    """One map the server offers."""

    name: str
    """What clients name it by; also `grid.name`."""
    source: str
    """Where it came from, as /api/maps lists it: a bundled name, the operator's path as given,
    or the path relative to the maps folder."""
    grid: GridMap
    doorways: tuple[Doorway, ...]


class MapCatalog:
    """Loads maps once and hands them out by name (thread-safe)."""

    def __init__(self, default: str, maps_dir: Path | None) -> None:
        self.default_source = default
        self._maps_dir = maps_dir
        self._lock = threading.RLock()
        self._by_source: dict[str, CatalogEntry] = {}
        self._by_name: dict[str, CatalogEntry] = {}

    def default(self) -> CatalogEntry:
        """The operator's default map (MapError when it cannot be loaded)."""
        return self._load(self.default_source, self.default_source)

    def loaded(self, source_or_name: str) -> CatalogEntry:
        """A map loaded before, by its source or its name (KeyError otherwise)."""
        with self._lock:
            entry = self._by_source.get(source_or_name) or self._by_name.get(source_or_name)
            if entry is None and source_or_name == self.default_source:
                entry = self.default()
            if entry is None:
                raise KeyError(source_or_name)
            return entry

    def resolve(self, requested: str) -> CatalogEntry:
        """The map a client names; MapError with a message fit to answer the client (it
        quotes at most a prefix of the name and never the file's content)."""
        with self._lock:
            known = self._by_name.get(requested)
            if known is not None:
                return known
            if requested in bundled_map_names():
                return self._load(requested, requested)
            if self._maps_dir is None:
                names = ", ".join(dict.fromkeys([*bundled_map_names(), *self._by_name]))
                raise MapError(
                    f"{quote(requested)}: unknown map (known: {names}; no maps folder is "
                    "set, so no other file is served)"
                )
            target = map_under(requested, self._maps_dir)
            source = str(PurePosixPath(requested))
            if source in self._by_source:
                return self._by_source[source]
            try:
                return self._load(source, target, root=self._maps_dir.resolve())
            except MapError as exc:
                # The loaders name the file by its full path; the client gave a relative name.
                reason = str(exc)
                for prefix in (str(target / "map.yaml"), str(target)):
                    reason = reason.removeprefix(f"{prefix}: ")
                raise MapError(f"{quote(requested)}: {reason}") from None

    def listing(self) -> list[CatalogEntry]:
        """Every bundled map, the default map, then the maps loaded since, in that order."""
        with self._lock:
            first = [self._load(n, n) for n in bundled_map_names()] + [self.default()]
            rest = [e for e in self._by_source.values() if e not in first]
            return list(dict.fromkeys(first + rest))

    def _load(self, source: str, path: str | Path, *, root: Path | None = None) -> CatalogEntry:
        with self._lock:
            entry = self._by_source.get(source)
            if entry is not None:
                return entry
            grid = load_map(path, root=root)
            name = self._free_name(grid.name, source)
            if name != grid.name:
                grid = replace(grid, name=name)
            entry = CatalogEntry(name, source, grid, tuple(find_doorways(grid)))
            self._by_source[source] = entry
            self._by_name[name] = entry
            return entry

    def _free_name(self, wanted: str, source: str) -> str:
        bundled = set(bundled_map_names())
        if source in bundled:
            return source
        for name in itertools.chain([wanted], (f"{wanted}-{k}" for k in itertools.count(2))):
            if name not in bundled and name not in self._by_name:
                return name
        raise AssertionError("unreachable")
