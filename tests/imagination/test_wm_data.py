from __future__ import annotations

import json

import numpy as np
import pytest
import torch

from robot_nav.imagination.data import (
    CameraInfo,
    DataFormatError,
    ShardWriter,
    StreamPosition,
    SyntheticConfig,
    WindowDataset,
    load_manifest,
    load_shard,
    synthetic_trajectories,
    write_synthetic,
)


def test_writer_roundtrip_and_stats(tmp_path):
    cfg = SyntheticConfig(trajectories=5, length=15, resolution=8, seed=3)
    trajs = synthetic_trajectories(cfg)
    man = write_synthetic(tmp_path / "d", cfg, frames_per_shard=32)
    assert man.frames == 75 and man.trajectories == 5
    assert sum(s.frames for s in man.shards) == 75 and len(man.shards) >= 2
    acts = np.concatenate([t.actions for t in trajs]).astype(np.float64)
    np.testing.assert_allclose(man.action_stats.mean, acts.mean(0), atol=1e-6)
    np.testing.assert_allclose(man.action_stats.std, acts.std(0), atol=1e-6)
    sh = load_shard(tmp_path / "d" / man.shards[0].file)
    n0 = man.shards[0].traj_lengths[0]
    np.testing.assert_array_equal(sh.rgb[:n0], trajs[0].rgb)
    np.testing.assert_allclose(sh.depth[:n0], trajs[0].depth, rtol=1e-3)
    np.testing.assert_allclose(sh.actions[: n0 - 1], trajs[0].actions)
    assert np.all(sh.actions[n0 - 1] == 0)  # padding row at the end of each trajectory
    assert str(sh.traj_text[0]) == trajs[0].instruction


def test_windows_stay_inside_trajectories(tmp_path):
    cfg = SyntheticConfig(trajectories=4, length=12, resolution=8)
    trajs = synthetic_trajectories(cfg)
    write_synthetic(tmp_path / "d", cfg, frames_per_shard=24)
    ds = WindowDataset(tmp_path / "d", 4, 4, epochs=1)
    wins = list(ds)
    assert len(wins) == 4 * (12 - 8 + 1) == ds.manifest.windows(8)
    all_acts = np.concatenate([t.actions for t in trajs])
    for w in wins:
        assert w.frames.shape == (8, 4, 8, 8) and w.actions.shape == (4, 4)
        # each window's actions are 4 consecutive actions of one trajectory
        a = w.actions.numpy()
        hits = [i for i in range(len(all_acts) - 3) if np.allclose(all_acts[i : i + 4], a)]
        assert hits


def test_long_trajectory_split_keeps_windows(tmp_path):
    cfg = SyntheticConfig(trajectories=1, length=50, resolution=8)
    (t,) = synthetic_trajectories(cfg)
    with ShardWriter(tmp_path / "d", 8, "x", CameraInfo.from_hfov(8), frames_per_shard=20, overlap=7) as w:
        w.append(t)
    man = load_manifest(tmp_path / "d")
    assert man.windows(8) == 50 - 8 + 1  # every window survives the cuts
    assert all(s.frames <= 20 for s in man.shards)


def test_stream_resume_position(syn_dir):
    ds = WindowDataset(syn_dir, 4, 4, seed=5, shards_in_memory=1)
    it = iter(ds)
    first = [next(it) for _ in range(13)]
    pos = ds.yielded
    nxt = [next(it) for _ in range(30)]  # crosses into a new epoch
    ds2 = WindowDataset(syn_dir, 4, 4, seed=5, shards_in_memory=1, position=pos)
    it2 = iter(ds2)
    for w in nxt:
        assert np.array_equal(next(it2).frames.numpy(), w.frames.numpy())
    assert pos == StreamPosition(0, 13) and len(first) == 13


def test_bad_inputs(tmp_path):
    with pytest.raises(DataFormatError, match=r"manifest\.json"):
        load_manifest(tmp_path)
    (tmp_path / "manifest.json").write_text("{not json")
    with pytest.raises(DataFormatError, match="not valid JSON"):
        load_manifest(tmp_path)
    (tmp_path / "manifest.json").write_text(json.dumps({"version": 1}))
    with pytest.raises(DataFormatError, match="missing"):
        load_manifest(tmp_path)
    (tmp_path / "s.npz").write_bytes(b"garbage")
    with pytest.raises(DataFormatError, match="unreadable"):
        load_shard(tmp_path / "s.npz")
    (t,) = synthetic_trajectories(SyntheticConfig(trajectories=1, length=9, resolution=8))
    with pytest.raises(DataFormatError, match="depth"):
        type(t)(t.rgb, t.depth[:, :4], t.poses, t.actions, "x", t.instruction_embedding, "s")
    bad = t.depth.copy()
    bad[0, 0, 0] = np.nan
    with pytest.raises(DataFormatError, match="non-finite"):
        type(t)(t.rgb, bad, t.poses, t.actions, "x", t.instruction_embedding, "s")


def test_compose_actions_is_se2_composition():
    from robot_nav.imagination.data import compose_actions

    a = np.array([[1.0, 0.0, np.pi / 2, 1.0], [1.0, 0.0, 0.0, 2.0]])
    np.testing.assert_allclose(compose_actions(a), [1.0, 1.0, np.pi / 2, 3.0], atol=1e-12)
    np.testing.assert_allclose(compose_actions(a[:1]), a[0], atol=1e-12)


def test_strided_windows_match_relative_poses(tmp_path):
    """A stride-s window takes every s-th frame, and its actions are the relative poses between them."""
    from robot_nav.imagination.data import strided_action_stats

    cfg = SyntheticConfig(trajectories=4, length=40, resolution=16, seed=3)
    write_synthetic(tmp_path / "d", cfg, frames_per_shard=64)
    ds1 = WindowDataset(tmp_path / "d", 2, 3, seed=0, epochs=1)
    ds3 = WindowDataset(tmp_path / "d", 2, 3, seed=0, epochs=1, stride=3)
    assert ds3.length == (2 + 3 - 1) * 3 + 1
    assert sum(1 for _ in ds3) < sum(1 for _ in ds1)
    for w in list(iter(ds3))[:10]:
        assert w.frames.shape[0] == 5 and w.actions.shape == (3, 4)
        for k in range(3):
            p0, p1 = w.poses[1 + k].double().numpy(), w.poses[2 + k].double().numpy()
            c, s = np.cos(p0[2]), np.sin(p0[2])
            d = p1[:2] - p0[:2]
            rel = [c * d[0] + s * d[1], -s * d[0] + c * d[1]]
            np.testing.assert_allclose(w.actions[k, :2].numpy(), rel, atol=1e-3)
    st = strided_action_stats(tmp_path / "d", 3)
    assert st.count > 0 and st.abs_mean[3] == pytest.approx(
        3 * load_manifest(tmp_path / "d").action_stats.abs_mean[3], rel=0.2
    )
    with pytest.raises(DataFormatError, match="stride"):
        WindowDataset(tmp_path / "d", 2, 3, stride=0)


def test_frames_to_tensor_maps_invalid_depth_to_zero():
    from robot_nav.imagination.data import frames_to_tensor

    d = np.full((1, 4, 4), 2.0, np.float32)
    d[0, 0, 0], d[0, 1, 1], d[0, 2, 2] = np.nan, np.inf, -np.inf
    x = frames_to_tensor(np.zeros((1, 4, 4, 3), np.uint8), d)
    assert torch.isfinite(x).all()
    assert float(x[0, 3, 0, 0]) == -1.0  # depth 0 -> channel -1
