"""Maps a client may name: bundled maps, or files inside `VACUUM_MAPS_DIR`, and nothing else.

Each hostile or careless map name answers a 422 naming the field `map` (never a 500), quotes
at most a prefix of the name and none of the file, and a map from elsewhere that carries a
bundled map's name never takes that name's place.
"""

from __future__ import annotations

import os
from pathlib import Path

import httpx
import numpy as np
import pytest
from PIL import Image

ROOT = Path(__file__).resolve().parents[2]
TWO_ROOMS = (Path(__file__).parent / "two_rooms.txt").read_text()
SECRET = "hunter2-do-not-echo"


def post_map(client: httpx.Client, name: str) -> httpx.Response:
    return client.post("/api/runs", json={"map": name, "pipeline": False, "speed": 1})


def assert_refused(answer: httpx.Response, *words: str) -> dict:
    assert answer.status_code == 422, answer.text
    body = answer.json()
    assert body["field"] == "map", body
    for word in words:
        assert word in body["detail"], body
    assert len(body["detail"]) < 400, body
    return body


@pytest.fixture
def maps_dir(tmp_path: Path) -> Path:
    """A maps folder with a good map, bad files of each kind, and a map outside it."""
    folder = tmp_path / "maps"
    folder.mkdir()
    (folder / "good.txt").write_text(TWO_ROOMS)
    (folder / "latin1.txt").write_bytes("#D.é\n".encode("latin-1"))
    (folder / "x.txt").mkdir()
    (folder / "broken.yaml").write_text(f"image: map.pgm\nresolution: [0.05\n{SECRET}: 1\n")
    (folder / "bad_value.yaml").write_text(
        f"image: map.pgm\nresolution: {SECRET}\norigin: [0, 0]\n"
    )
    outside = tmp_path / "outside"
    outside.mkdir()
    (outside / "elsewhere.txt").write_text(TWO_ROOMS)
    Image.fromarray(np.full((40, 40), 254, dtype=np.uint8)).save(outside / "floor.png")
    (folder / "peek.yaml").write_text(
        "image: ../outside/floor.png\nresolution: 0.05\norigin: [0, 0]\n"
    )
    Image.fromarray(np.full((40, 40), 254, dtype=np.uint8)).save(folder / "floor.png")
    (folder / "nan.yaml").write_text("image: floor.png\nresolution: 0.05\norigin: [.nan, 0]\n")
    os.symlink(outside / "elsewhere.txt", folder / "link.txt")
    return folder


def test_without_a_maps_folder_only_served_names_are_accepted(serve, settings_for_tests):
    with serve(settings_for_tests()) as base, httpx.Client(base_url=base, timeout=30) as c:
        assert_refused(post_map(c, str(ROOT / "tests/api/two_rooms.txt")), "no maps folder")
        assert_refused(post_map(c, "../tests/api/two_rooms.txt"), "unknown map")
        assert_refused(post_map(c, "maps/bookstore/map.yaml"), "unknown map")
        assert_refused(post_map(c, "/etc/passwd.txt"), "unknown map")
        assert_refused(post_map(c, "a" * 300 + ".txt"), "304 characters")
        assert post_map(c, "bookstore").status_code == 201
        # The default map: by the name /api/maps lists, and by the source it lists.
        assert post_map(c, "two_rooms").json()["map_name"] == "two_rooms"


def test_files_under_the_maps_folder_load_and_bad_ones_answer_422(
    maps_dir, serve, settings_for_tests
):
    settings = settings_for_tests(maps_dir=maps_dir)
    with serve(settings) as base, httpx.Client(base_url=base, timeout=30) as c:
        run = post_map(c, "good.txt")
        assert run.status_code == 201, run.text
        assert run.json()["map_name"] == "good" and run.json()["map"] == "good.txt"
        listed = {m["name"]: m for m in c.get("/api/maps").json()}
        assert listed["good"]["source"] == "good.txt"
        assert post_map(c, "good").status_code == 201  # by its listed name from now on

        assert_refused(post_map(c, "latin1.txt"), "latin1.txt", "not UTF-8")
        assert_refused(post_map(c, "x.txt"), "x.txt", "folder")
        assert_refused(post_map(c, "n" * 300 + ".txt"), "too long", "304 characters")
        assert_refused(post_map(c, "../outside/elsewhere.txt"), "without '..'")
        assert_refused(post_map(c, str(maps_dir.parent / "outside/elsewhere.txt")), "relative")
        assert_refused(post_map(c, "link.txt"), "outside the maps folder")
        assert_refused(post_map(c, "peek.yaml"), "image", "outside the maps folder")
        assert_refused(post_map(c, "missing.txt"), "no such map")
        assert_refused(post_map(c, "bad\x00name.txt"), "not a usable map name")
        assert_refused(post_map(c, "nan.yaml"), "'origin' must be a list")
        for name in ("broken.yaml", "bad_value.yaml"):
            body = assert_refused(post_map(c, name), name)
            assert SECRET not in body["detail"] and str(maps_dir) not in body["detail"], body
        assert "not valid YAML at line 3" in assert_refused(post_map(c, "broken.yaml"))["detail"]


def test_a_map_named_like_a_bundled_one_does_not_replace_it(
    tmp_path, maps_dir, serve, settings_for_tests
):
    (maps_dir / "custom_house.txt").write_text(TWO_ROOMS)
    default = tmp_path / "bookstore.txt"  # the operator's --map, named like a bundled map
    default.write_text(TWO_ROOMS)
    settings = settings_for_tests(map=str(default), maps_dir=maps_dir)
    with serve(settings) as base, httpx.Client(base_url=base, timeout=30) as c:
        assert c.get("/api/health").json()["map"] == "bookstore-2"
        listed = {m["name"]: m for m in c.get("/api/maps").json()}
        assert listed["bookstore"]["source"] == "bookstore"
        assert listed["bookstore-2"]["source"] == str(default)
        assert listed["bookstore"]["rows"] != listed["bookstore-2"]["rows"]

        shadow = post_map(c, "custom_house.txt")
        assert shadow.status_code == 201 and shadow.json()["map_name"] == "custom_house-2"
        bundled = post_map(c, "custom_house")
        assert bundled.status_code == 201 and bundled.json()["map_name"] == "custom_house"
        listed = {m["name"]: m for m in c.get("/api/maps").json()}
        assert listed["custom_house"]["source"] == "custom_house"
        assert listed["custom_house-2"]["rows"] == 7 != listed["custom_house"]["rows"]
        assert c.post("/api/runs", json={}).json()["map_name"] == "bookstore-2"
