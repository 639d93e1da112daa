from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from robot_nav.errors import ConfigError
from robot_nav.imagination.data import CameraInfo
from robot_nav.imagination.evaluate import (
    EvalConfig,
    action_discrimination,
    depth_abs_rel,
    depth_delta,
    forward_warp,
    psnr,
    reprojection_baseline,
    run_eval_wm,
    sigma_error_correlation,
    ssim,
)


def test_psnr_hand_computed():
    a = np.zeros((4, 4, 3))
    b = np.full((4, 4, 3), 0.1)
    assert psnr(a, b) == pytest.approx(20.0)  # 10 log10(1 / 0.01)
    assert psnr(a, a) == math.inf


def test_ssim_properties():
    rng = np.random.default_rng(0)
    x = rng.random((32, 32, 3))
    assert ssim(x, x) == pytest.approx(1.0)
    n = rng.normal(0, 1, x.shape)
    assert ssim(x, x + 0.3 * n) < ssim(x, x + 0.1 * n) < 0.99
    # white image signal (var 1/12) + white noise (var s^2): SSIM ~ structure term 2 var / (2 var + s^2)
    assert ssim(x, x + 0.2 * n) == pytest.approx(2 / 12 / (2 / 12 + 0.04), abs=0.05)
    # constant images differing by a luminance offset: hand-computed (2ab + c1) / (a^2 + b^2 + c1)
    a, b, c1 = 0.5, 0.6, 0.01**2
    assert ssim(np.full((16, 16), a), np.full((16, 16), b)) == pytest.approx(
        (2 * a * b + c1) / (a * a + b * b + c1)
    )


def test_depth_metrics_hand_computed():
    gt = np.array([[1.0, 2.0], [4.0, 0.0]])  # 0 = invalid
    pred = np.array([[1.1, 3.0], [4.0, 9.0]])
    assert depth_abs_rel(pred, gt) == pytest.approx((0.1 + 0.5 + 0.0) / 3)
    assert depth_delta(pred, gt) == pytest.approx(2 / 3)  # 3/2 = 1.5 fails the 1.25 threshold


def test_forward_warp_identity_and_translation():
    cam = CameraInfo.from_hfov(32, 90.0, cam_height=0.3)
    rgb = np.random.default_rng(0).integers(0, 255, (32, 32, 3), dtype=np.uint8)
    depth = np.full((32, 32), 3.0, np.float32)  # fronto-parallel wall 3 m ahead
    p = np.array([1.0, 2.0, 0.7])
    w_rgb, w_d, valid = forward_warp(rgb, depth, cam, p, p)
    assert valid.all() and np.array_equal(w_rgb, rgb) and np.allclose(w_d, depth)
    # drive 1 m forward (along the heading): the wall is now 2 m away, the image zooms in
    q = p + np.array([math.cos(0.7), math.sin(0.7), 0.0])
    _, w_d, valid = forward_warp(rgb, depth, cam, p, q)
    assert np.allclose(w_d[valid], 2.0, atol=1e-5)
    # magnification 3/2 spreads the 32x32 points over the whole image with gaps: ~ (2/3)^2 of it is hit
    assert 0.35 < valid.mean() < 0.55 and valid[0].any() and valid[-1].any() and valid[:, 0].any()
    fr, fd = reprojection_baseline(rgb.astype(np.float64) / 255, depth, cam, p, q)
    assert np.allclose(fd, 2.0, atol=1e-3) and fr.shape == (32, 32, 3)  # holes inpainted
    # turn left in place by one pixel's angle at the centre: content moves right by ~1 px
    fx = cam.fx
    r = np.array([1.0, 2.0, 0.7 + math.atan(1.0 / fx)])
    w_rgb, _, valid = forward_warp(rgb, depth, cam, p, r)
    assert np.array_equal(w_rgb[16, 17], rgb[16, 16])
    rr, rd = reprojection_baseline(rgb, depth, cam, p, r)
    assert rr.shape == rgb.shape and (rd > 0).all()


def test_discrimination_and_correlation():
    assert action_discrimination(np.array([1, 2, 3]), np.array([2, 1, 3])) == pytest.approx(0.5)
    s = np.array([0.1, 0.2, 0.3, 0.4])
    r, rho = sigma_error_correlation(s, 2 * s + 1)
    assert r == pytest.approx(1.0) and rho == pytest.approx(1.0)
    assert all(math.isnan(v) for v in sigma_error_correlation(np.ones(4), s))


def test_eval_wm_end_to_end(wm_ckpt, syn_dir, tmp_path):
    out = tmp_path / "eval.json"
    res = run_eval_wm(
        EvalConfig(
            data=str(syn_dir),
            ckpt=str(wm_ckpt),
            teacher=str(wm_ckpt),
            teacher_steps=2,
            windows=4,
            samples=2,
            json_out=str(out),
            bf16=False,
            rrd=str(tmp_path / "wm.rrd"),
            rrd_windows=2,
        )
    )
    assert out.exists()
    assert (tmp_path / "wm.rrd").stat().st_size > 1000
    assert 0.0 <= res["action_discrimination"]["student"]["other_window"] <= 1.0
    assert len(res["vae_reconstruction"]) == 4 and "psnr" in res["vae_reconstruction"][0]
    for key in ("tau", "model", "baselines", "action_discrimination", "sigma_error_correlation", "latency"):
        assert key in res
    assert res["tau"] == [1, 2, 3, 4] and len(res["model"]["student"]) == 4 and "teacher" in res["model"]
    assert set(res["baselines"]) == {"copy_last", "reprojection"}
    assert set(res["baselines"]["copy_last"][0]) == {"psnr", "ssim", "abs_rel", "delta_125"}


def test_eval_wm_ckpt_steps_pairs_runs(wm_ckpt, syn_dir):
    """The same seed gives the same windows and noise: a rerun is identical, another --ckpt-steps is not."""
    cfg = EvalConfig(data=str(syn_dir), ckpt=str(wm_ckpt), windows=4, samples=2, bf16=False)
    a, b = run_eval_wm(cfg), run_eval_wm(cfg)
    assert a["model"] == b["model"] and a["sigma_error_correlation"] == b["sigma_error_correlation"]
    c = run_eval_wm(dataclasses.replace(cfg, ckpt_steps=1))
    assert c["latency"]["student"]["steps"] == 1 and a["latency"]["student"]["steps"] != 1
    assert c["model"] != a["model"] and c["baselines"] == a["baselines"]  # same windows, other sampler
    with pytest.raises(ConfigError, match="ckpt_steps"):
        EvalConfig(ckpt_steps=0)


def test_eval_wm_attention_kernel_pairs_runs(wm_ckpt, syn_dir, capsys):
    """`attention` reaches the evaluated model: fp32 bmm gives the flash kernel's metrics up to rounding on
    the same windows and noise; a bad kernel is refused naming it, also from the CLI."""
    from robot_nav.cli import main

    cfg = EvalConfig(data=str(syn_dir), ckpt=str(wm_ckpt), windows=4, samples=2, bf16=False)
    a = run_eval_wm(cfg)
    b = run_eval_wm(dataclasses.replace(cfg, attention="bmm"))
    assert b["config"]["attention"] == "bmm" and a["config"]["attention"] == "sdpa"
    assert b["baselines"] == a["baselines"]
    for ma, mb in zip(a["model"]["student"], b["model"]["student"], strict=True):
        assert ma["psnr"] == pytest.approx(mb["psnr"], abs=1e-3)
        assert ma["abs_rel"] == pytest.approx(mb["abs_rel"], abs=1e-4)
    with pytest.raises(ConfigError, match=r"'flash'"):
        EvalConfig(attention="flash")
    rc = main(["eval-wm", "--data", str(syn_dir), "--ckpt", str(wm_ckpt), "--attention", "fast"])
    assert rc == 2 and "'fast'" in capsys.readouterr().err
