"""`collect` against the real simulator and scene registry (skipped if those rooms are missing)."""

from __future__ import annotations

import numpy as np
import pytest

from robot_nav.imagination.data import WindowDataset, load_manifest, load_shard


@pytest.mark.slow  # loads the sentence encoder and builds one apartment (~20 s)
def test_collect_small(tmp_path):
    pytest.importorskip("robot_nav.sim")
    pytest.importorskip("robot_nav.scenes.registry")
    from robot_nav.imagination.collect import CollectConfig, run_collect

    man = run_collect(
        CollectConfig(out=str(tmp_path / "d"), frames=40, resolution=32, max_scenes=1, traj_frames=(10, 20))
    )
    assert man.frames >= 40 and man.resolution == 32 and man.camera.width == 32
    sh = load_shard(tmp_path / "d" / man.shards[0].file)
    assert sh.rgb.shape[1:] == (32, 32, 3) and np.isfinite(sh.depth.astype(np.float32)).all()
    # stored actions are the executed relative motion between consecutive ground-truth poses
    s, e = int(sh.traj_start[0]), int(sh.traj_start[1])
    p0, p1, a = sh.poses[s], sh.poses[s + 1], sh.actions[s]
    c, si = np.cos(p0[2]), np.sin(p0[2])
    d = p1[:2] - p0[:2]
    np.testing.assert_allclose(a[:2], [c * d[0] + si * d[1], -si * d[0] + c * d[1]], atol=1e-5)
    assert e - s >= 8 and load_manifest(tmp_path / "d").action_stats.count == man.frames - man.trajectories
    assert next(iter(WindowDataset(tmp_path / "d", 4, 4))).frames.shape == (8, 4, 32, 32)


@pytest.mark.parametrize(
    "kw, msg",
    [({"workers": 0}, "--workers"), ({"workers": True}, "--workers"),
     ({"traj_frames": (30, 20)}, "--traj-frames"), ({"traj_frames": (4, 20)}, "--traj-frames")],
)  # fmt: skip
def test_collect_config_refuses(kw, msg):
    from robot_nav.errors import ConfigError
    from robot_nav.imagination.collect import CollectConfig

    with pytest.raises(ConfigError, match=msg):
        CollectConfig(**kw)


@pytest.mark.slow  # two chunks, collected twice (~40 s)
def test_collect_parallel_chunks_match_sequential(tmp_path):
    """`workers` only changes where the chunks run: the merged data set is the same as one after another."""
    pytest.importorskip("robot_nav.sim")
    pytest.importorskip("robot_nav.scenes.registry")
    from robot_nav.imagination.collect import CollectConfig, run_collect

    kw = dict(frames=60, resolution=16, traj_frames=(10, 20), chunks=2, seed=5, trajectories_per_scene=2)
    seq = run_collect(CollectConfig(out=str(tmp_path / "seq"), **kw))
    par = run_collect(CollectConfig(out=str(tmp_path / "par"), workers=2, **kw))
    assert (seq.frames, seq.trajectories, seq.scenes) == (par.frames, par.trajectories, par.scenes)
    for a, b in zip(seq.shards, par.shards, strict=True):
        sa, sb = load_shard(tmp_path / "seq" / a.file), load_shard(tmp_path / "par" / b.file)
        np.testing.assert_array_equal(sa.rgb, sb.rgb)
        np.testing.assert_array_equal(sa.actions, sb.actions)
