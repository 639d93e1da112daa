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
