from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pytest

from robot_nav.errors import ConfigError
from robot_nav.language.data import (
    PatchDataset,
    load_dataset,
    pixel_rooms,
    room_index_grid,
    save_dataset,
    synthetic_dataset,
)
from robot_nav.robot.types import CameraIntrinsics


@dataclass(frozen=True)
class _Room:
    type: str
    polygon: tuple

    @property
    def area(self) -> float:
        xs, ys = zip(*self.polygon, strict=True)
        return (max(xs) - min(xs)) * (max(ys) - min(ys))


def test_pixel_rooms_back_projects_into_the_right_polygon():
    rooms = [
        _Room("kitchen", ((0, 0), (2, 0), (2, 2), (0, 2))),
        _Room("bedroom", ((2, 0), (4, 0), (4, 2), (2, 2))),
    ]
    grid, origin, types = room_index_grid(rooms, 0.05, (0, 0, 4, 2))
    assert types == ("bedroom", "kitchen")
    intr = CameraIntrinsics.from_hfov(32, 32, 60.0)
    # camera at (1, 1, 0.5) looking along +x (optical z = map x, optical x = -map y, optical y = -map z)
    T = np.array([[0, 0, 1, 1.0], [-1, 0, 0, 1.0], [0, -1, 0, 0.5], [0, 0, 0, 1]], dtype=np.float64)
    depth = np.full((32, 32), 0.5, np.float32)  # hits at x ~ 1.5: kitchen
    assert (pixel_rooms(depth, intr, T, grid, origin, 0.05)[16, 12:20] == types.index("kitchen")).all()
    depth[:] = 2.0  # hits at x ~ 3: bedroom
    assert (pixel_rooms(depth, intr, T, grid, origin, 0.05)[16, 12:20] == types.index("bedroom")).all()
    depth[:] = 0.0  # no return -> no label
    assert (pixel_rooms(depth, intr, T, grid, origin, 0.05) == -1).all()


def test_remap_concat_and_cache_roundtrip(tmp_path):
    a = synthetic_dataset(3, classes=3, rooms=2, size=32, grid=4, seed=0)
    b = PatchDataset(
        a.images, a.object_labels, a.room_labels, ("x", "class_1", "class_0"), ("room_1", "room_0")
    )
    c = PatchDataset.concat([a, b])
    assert len(c) == 6 and set(c.object_classes) == {"class_0", "class_1", "class_2", "x"}
    # the same pixel keeps its class name across the remap
    i = np.argwhere(a.object_labels[0] >= 0)[0]
    name_a = a.object_classes[a.object_labels[0][tuple(i)]]
    assert c.object_classes[c.object_labels[0][tuple(i)]] == name_a
    path = tmp_path / "ds.npz"
    save_dataset(c, path)
    d = load_dataset(path)
    assert d.object_classes == c.object_classes and np.array_equal(d.object_labels, c.object_labels)
    assert d.color_labels is None  # a part without colour labels: the concat has none


def test_colour_labels_survive_remap_concat_and_cache(tmp_path):
    a = synthetic_dataset(3, classes=3, rooms=2, size=32, grid=4, seed=0, colors=4)
    assert a.color_labels is not None and a.color_labels.shape == a.object_labels.shape
    assert set(np.unique(a.color_labels)) <= {-1, 0, 1, 2, 3} and (a.color_labels >= 0).any()
    # colour only where an object (not the class-0 background) is
    assert np.all(a.object_labels[a.color_labels >= 0] > 0)
    c = PatchDataset.concat([a, a.remap(("class_2", "class_0", "class_1"), a.room_classes)])
    assert np.array_equal(c.color_labels, np.concatenate([a.color_labels, a.color_labels]))
    save_dataset(c, tmp_path / "c.npz")
    assert np.array_equal(load_dataset(tmp_path / "c.npz").color_labels, c.color_labels)
    with pytest.raises(ConfigError, match="color_labels"):
        PatchDataset(
            a.images, a.object_labels, a.room_labels, a.object_classes, a.room_classes, (), a.color_labels[:1]
        )


def test_render_views_of_a_procedural_scene():
    pytest.importorskip("pybullet")
    from robot_nav.language.data import render_views
    from robot_nav.scenes.build import build_scene
    from robot_nav.scenes.procedural import generate_apartment

    spec = generate_apartment(3, name="lang_test_3", split="train")
    ds = render_views(spec, build_scene(spec), 3, seed=0)
    assert ds.images.shape == (3, 128, 128, 3) and ds.object_labels.shape == (3, 8, 8)
    assert "wall" in ds.object_classes or "floor" in ds.object_classes
    assert set(ds.room_classes) <= {r.type for r in spec.rooms}
    assert (ds.object_labels >= 0).mean() > 0.9 and (ds.room_labels >= 0).mean() > 0.5
    # colour labels: the colour word of the spec object under the patch (walls/floors have none)
    from robot_nav.language.vocab import COLOR_WORDS
    from robot_nav.tasks.instructions import color_name

    assert ds.color_labels is not None and ds.color_labels.shape == ds.object_labels.shape
    labelled = ds.color_labels >= 0
    assert labelled.any()
    bg = [ds.object_classes.index(c) for c in ("wall", "floor", "ceiling") if c in ds.object_classes]
    assert not np.isin(ds.object_labels[labelled], bg).any()
    words = {COLOR_WORDS[k] for k in np.unique(ds.color_labels[labelled])}
    assert words <= {color_name(o.color) for o in spec.objects}


@pytest.mark.slow
def test_render_split_in_worker_processes_gives_the_same_dataset(tmp_path, monkeypatch):
    pytest.importorskip("pybullet")
    from robot_nav.language.data import render_split

    monkeypatch.setenv("ROBOT_NAV_CACHE", str(tmp_path / "a"))
    one = render_split("val_unseen", 2, max_scenes=3, seed=5, log=lambda s: None, workers=1)
    monkeypatch.setenv("ROBOT_NAV_CACHE", str(tmp_path / "b"))
    two = render_split("val_unseen", 2, max_scenes=3, seed=5, log=lambda s: None, workers=2)
    assert len(one) == len(two) == 6
    assert one.object_classes == two.object_classes and one.room_classes == two.room_classes
    assert np.array_equal(one.images, two.images) and np.array_equal(one.object_labels, two.object_labels)


def test_render_split_rejects_zero_workers():
    from robot_nav.errors import ConfigError
    from robot_nav.language.data import render_split

    with pytest.raises(ConfigError, match="workers"):
        render_split("train", 1, workers=0)
