"""R2V floor-plan import: a hand-written plan, skip reasons, and a couple of shared plans (if present)."""

from __future__ import annotations

import pytest

from robot_nav.errors import SceneError
from robot_nav.paths import shared_dir
from robot_nav.scenes.floorplan import FloorplanConfig, FloorplanSkip, import_floorplan, parse_r2v
from robot_nav.scenes.navgrid import build_navgrid

# Two rooms side by side (each 200 x 200 px) joined by a 40 px door; doors of 40 px -> 0.8 m (0.02 m/px)
TINY = """\
0\t0\t400\t0\twall\t1\t1
400\t0\t400\t200\twall\t1\t1
400\t200\t0\t200\twall\t1\t1
0\t200\t0\t0\twall\t1\t1
200\t0\t200\t200\twall\t1\t1
200\t80\t200\t120\tdoor\t1\t1
100\t0\t140\t0\tdoor\t1\t1
90\t90\t110\t110\tbedroom\t1\t1
290\t90\t310\t110\tkitchen\t1\t1
320\t5\t395\t35\tcooking_counter\t1\t1
"""


def test_tiny_plan(tmp_path):
    f = tmp_path / "tiny.txt"
    f.write_text(TINY)
    s = import_floorplan(f)
    assert s.source == "floorplan" and s.metadata.source_file == "tiny.txt"
    assert abs(s.metadata.scale_m_per_px - 0.02) < 1e-9
    assert sorted(r.type for r in s.rooms) == ["bedroom", "kitchen"]
    for r in s.rooms:
        assert 13.0 < r.area < 16.5  # 4 x 4 m minus the walls
    assert abs(s.area_m2 - 32.0) < 2.5
    assert any(o.category == "counter" for o in s.objects)
    assert sum(len(w.doors) for w in s.walls) == 1  # the door to the outside (y = 0 px) is closed
    assert any(o.category == "bed" for o in s.objects)  # furniture by room type
    bare = import_floorplan(f, config=FloorplanConfig(furnish=False))
    g = build_navgrid(bare, 0.2)
    d = g.geodesic_distance((2.0, 2.0), (6.0, 2.0))  # through the 0.8 m door at (4, 2)
    assert 4.0 <= d < 4.3


def test_tiny_plan_without_the_inner_door_is_skipped(tmp_path):
    f = tmp_path / "closed.txt"
    f.write_text("\n".join(ln for ln in TINY.splitlines() if not ln.startswith("200\t80")))
    with pytest.raises(FloorplanSkip) as e:
        import_floorplan(f, config=None)
    assert e.value.reason in ("room_unreachable", "no_doors")  # its only door leads outside: closed


def test_malformed_files(tmp_path):
    f = tmp_path / "bad.txt"
    f.write_text("0 0 10 x wall 1 1\n")
    with pytest.raises(SceneError, match=r"bad.txt:1: coordinates must be numbers"):
        parse_r2v(f)
    with pytest.raises(FloorplanSkip) as e:
        import_floorplan(f)
    assert e.value.reason == "parse_error"
    f.write_text("0\t0\t10\t0\twall\t1\t1\n")
    with pytest.raises(FloorplanSkip) as e:
        import_floorplan(f)
    assert e.value.reason == "no_walls"


SHARED = sorted((shared_dir() / "floorplans" / "r2v").glob("*.txt"))[:3]


@pytest.mark.skipif(not SHARED, reason="shared floor plans not available")
def test_shared_plans_import_connected():
    ok = 0
    for f in SHARED:
        try:
            s = import_floorplan(f)
        except FloorplanSkip:
            continue
        ok += 1
        assert s.rooms and s.start_hint is not None
        g = build_navgrid(s, 0.22)
        assert g.is_navigable(s.start_hint[:2])
        assert 15 < s.area_m2 < 400
    assert ok >= 2
