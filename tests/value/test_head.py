"""The I2V head: dense cues from predicted depth, non-negative weights, [0, 1] output, weights I/O."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import torch

from robot_nav.errors import CheckpointError, ConfigError
from robot_nav.mapping.synthetic import forward_camera
from robot_nav.robot.types import CameraIntrinsics
from robot_nav.value.head import (
    CUE_NAMES,
    LEGACY_CUES,
    CueConfig,
    HeadInit,
    HeadMeta,
    I2VHead,
    dense_cues,
    head_init,
    legacy_head_path,
    load_head,
    save_head,
)

K64 = CameraIntrinsics.from_hfov(64, 64, 79.0)
CAM = forward_camera(0.3)


def _floor_and_wall() -> np.ndarray:
    """Level camera 0.3 m up: floor below the horizon up to 3 m, a wall at 3 m above it."""
    v = np.arange(64, dtype=np.float64)[:, None].repeat(64, 1)
    dy = (v - K64.cy) / K64.fy
    with np.errstate(divide="ignore"):
        floor = np.where(dy > 1e-6, 0.3 / dy, np.inf)
    return np.minimum(floor, 3.0)


def test_dense_cues_floor_wall_and_spread() -> None:
    depth = _floor_and_wall()[None]
    spread = np.zeros_like(depth)
    spread[0, :, :10] = 1.0  # very uncertain left columns
    cues, valid = dense_cues(np.full_like(depth, 0.5), depth, K64, CAM, depth_spread=spread)
    assert cues.shape == (1, 7, 64, 64) and cues.dtype == np.float32 and valid.all()
    assert cues.min() >= 0 and cues.max() <= 1
    a, g, lm, r, f, o, u = cues[0]
    assert np.all(g == 0) and np.all(lm == 0) and np.all(r == 0)  # (N, H, W) alignment: s only
    assert f[60, 32] > 0.95 and f[5, 32] < 0.05  # bottom rows: floor; top rows: the wall
    assert o[5, 32] > 0.03 and o[60, 32] < 0.02  # the wall is an obstacle, the floor is not
    near = dense_cues(np.zeros((1, 64, 64)), np.full((1, 64, 64), 0.6), K64, CAM)[0][0, 5]
    assert near[5, 32] > o[5, 32]  # nearer obstacles weigh more
    assert np.allclose(u[:, :10], 1.0) and np.allclose(u[:, 20:], 0.0)
    assert np.allclose(a, 0.5)


def test_dense_cues_invalid_depth_is_zero_and_masked() -> None:
    depth = np.zeros((1, 64, 64))
    depth[0, :, 32:] = 6.0  # "no return" at the model's saturation depth
    cues, valid = dense_cues(np.ones((1, 64, 64)), depth, K64, CAM)
    assert not valid.any() and np.all(cues == 0)


def test_head_weights_are_non_negative_and_output_in_unit_interval() -> None:
    torch.manual_seed(0)
    head = I2VHead()
    with torch.no_grad():
        head.w_raw.copy_(torch.randn(4) * 5)
        head.bias.fill_(3.0)
    w = head.cue_weights()
    assert torch.all(w >= 0) and torch.isclose(w.sum(), torch.tensor(1.0))
    cues = torch.rand(3, 4, 8, 8)
    with torch.no_grad():
        pi = head(cues)
    assert pi.shape == (3, 8, 8) and float(pi.min()) >= 0 and float(pi.max()) <= 1


def test_head_is_monotone_in_its_cues() -> None:
    head = I2VHead(HeadInit(weights=(0.25, 0.25, 0.25, 0.25), bias=0.0, temperature=0.5))
    base = np.full((1, 4, 1, 1), 0.5, dtype=np.float32)
    ref = head.confidence(base)[0, 0, 0]
    for c, sign in ((0, 1), (1, 1), (2, -1), (3, -1)):
        up = base.copy()
        up[0, c] = 1.0
        assert np.sign(head.confidence(up)[0, 0, 0] - ref) == sign


def test_head_init_validation() -> None:
    with pytest.raises(ConfigError, match="weights"):
        HeadInit(weights=(1.0, 0.0, 1.0, 1.0))
    with pytest.raises(ConfigError, match="temperature"):
        HeadInit(temperature=0.0)
    with pytest.raises(ConfigError, match="obstacle_range"):
        CueConfig(obstacle_range=-1.0)


def test_head_save_load_roundtrip_and_errors(tmp_path: Path) -> None:
    head = I2VHead(HeadInit(weights=(0.7, 0.1, 0.1, 0.1), bias=0.3, temperature=0.4))
    meta = HeadMeta("true_frames", "geodesic progress", "{}", "{}", json.dumps({"loss": 0.5}))
    p = tmp_path / "h.safetensors"
    save_head(head, meta, p)
    loaded, m = load_head(p)
    assert m == meta and "true_frames" in loaded.source
    cues = np.random.default_rng(0).random((2, 4, 5, 5)).astype(np.float32)
    assert np.allclose(loaded.confidence(cues), head.confidence(cues), atol=1e-6)
    with pytest.raises(CheckpointError, match=r"missing\.safetensors"):
        load_head(tmp_path / "missing.safetensors")
    bad = tmp_path / "bad.safetensors"
    bad.write_bytes(b"not a safetensors file")
    with pytest.raises(CheckpointError, match=r"bad\.safetensors"):
        load_head(bad)


def test_head_picks_its_cues_from_the_full_stack() -> None:
    head = I2VHead(HeadInit(weights=(0.6, 0.4), bias=-0.2, temperature=0.3, cues=("goal", "obstacle")))
    full = np.random.default_rng(1).random((2, len(CUE_NAMES), 4, 4)).astype(np.float32)
    own = full[:, [CUE_NAMES.index("goal"), CUE_NAMES.index("obstacle")]]
    assert np.allclose(head.confidence(full), head.confidence(own))
    more_goal = full.copy()
    more_goal[:, CUE_NAMES.index("goal")] += 0.5
    assert np.all(head.confidence(more_goal) > head.confidence(full))  # goal is a value cue
    with pytest.raises(ValueError, match="channels"):
        head.confidence(full[:, :3])
    with pytest.raises(ConfigError, match="cues"):
        HeadInit(weights=(1.0,), cues=("smell",))
    with pytest.raises(ConfigError, match="weights"):
        HeadInit(weights=(1.0, 1.0), cues=("goal",))


def test_goal_cue_head_scores_a_view_of_the_goal_above_one_without() -> None:
    depth = np.full((2, 64, 64), 2.0)
    align = np.zeros((2, 4, 64, 64))
    align[0, 1, 20:40, 20:40] = 0.9  # view 0 shows the goal landmark
    cues, _ = dense_cues(align, depth, K64, CAM)
    head = I2VHead(head_init(("goal", "traversability", "obstacle")))
    pi = head.confidence(cues)
    assert pi[0].mean() > pi[1].mean() and pi[0, 30, 30] > pi[0, 5, 5]


def test_legacy_weights_load_as_the_four_cue_head(tmp_path: Path) -> None:
    head, meta = load_head(legacy_head_path())  # the progress-fitted head, kept for A/B
    assert head.cue_names == LEGACY_CUES and meta.cues == json.dumps(list(LEGACY_CUES))
    # a file written before the cue set was stored (no "cues" metadata) loads as the legacy head too
    from safetensors.torch import save_file

    old = tmp_path / "old.safetensors"
    meta_old = {"inputs": "imagined", "target": "t", "cue_config": "{}", "fit_config": "{}", "summary": "{}"}
    save_file({k: v.contiguous() for k, v in head.state_dict().items()}, str(old), metadata=meta_old)
    again, _ = load_head(old)
    cues = np.random.default_rng(0).random((1, len(CUE_NAMES), 3, 3)).astype(np.float32)
    assert again.cue_names == LEGACY_CUES and np.allclose(again.confidence(cues), head.confidence(cues))


def test_seven_cue_head_roundtrip(tmp_path: Path) -> None:
    head = I2VHead(head_init(CUE_NAMES, bias=0.1, temperature=0.5))
    meta = HeadMeta("true_frames", "goal region", "{}", "{}", "{}", cues=json.dumps(list(CUE_NAMES)))
    save_head(head, meta, tmp_path / "h.safetensors")
    loaded, m = load_head(tmp_path / "h.safetensors")
    assert loaded.cue_names == CUE_NAMES and m.cues == meta.cues
    cues = np.random.default_rng(0).random((2, len(CUE_NAMES), 5, 5)).astype(np.float32)
    assert np.allclose(loaded.confidence(cues), head.confidence(cues), atol=1e-6)
    bad = HeadMeta("true_frames", "goal region", "{}", "{}", "{}", cues=json.dumps(["goal"]))
    save_head(head, bad, tmp_path / "bad_cues.safetensors")  # seven weights, one cue named
    with pytest.raises(CheckpointError, match="bad_cues"):
        load_head(tmp_path / "bad_cues.safetensors")
