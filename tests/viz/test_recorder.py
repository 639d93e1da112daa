"""RunRecorder: streams to file, stores the config, survives SIGKILL up to the last flushed step."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

from robot_nav.errors import RobotNavError
from robot_nav.robot.types import CameraIntrinsics, GroundTruth, Observation, Pose2D, VelocityProfile
from robot_nav.viz import RunRecorder, to_jsonable

RERUN = shutil.which("rerun") or next(
    (str(p) for p in [Path(sys.executable).parent / "rerun"] if p.is_file()), None
)  # the rerun-sdk CLI, also when the venv is not activated
pytest.importorskip("rerun")


def _print(path) -> str:
    if RERUN is None:
        pytest.skip("rerun CLI not on PATH")
    out = subprocess.run([RERUN, "rrd", "print", str(path)], capture_output=True, text=True, timeout=60)
    return out.stdout + out.stderr


def _obs(k: int) -> tuple[Observation, GroundTruth]:
    intr = CameraIntrinsics.from_hfov(32, 24, 79.0)
    rgb = np.full((24, 32, 3), k % 255, np.uint8)
    depth = np.full((24, 32), 1.5, np.float32)
    obs = Observation(0.1 * k, rgb, depth, Pose2D(0.1 * k, 0, 0), 0.1, 0.0, intr, np.eye(4))
    seg = np.zeros((24, 32), np.int32)
    seg[:, :10] = -1
    gt = GroundTruth(0.1 * k, Pose2D(0.1 * k, 0.01, 0), seg, {0: "wall"}, collisions=0)
    return obs, gt


def test_recording_has_streams_and_config(tmp_path):
    path = tmp_path / "run.rrd"
    with RunRecorder(path, config={"physics_hz": 240, "name": "t"}) as rec:
        obs, gt = _obs(0)
        rec.log_camera(obs.intrinsics, obs.T_base_camera)
        for k in range(5):
            obs, gt = _obs(k)
            rec.set_time(k, obs.stamp)
            rec.log_observation(obs)
            rec.log_ground_truth(gt)
            rec.log_odometry(obs.odom)
            z = np.zeros(3)
            rec.log_profile(VelocityProfile(0.01, np.ones(3), z, z, z, z, z, z, z, 2.0, 0.0), obs.stamp)
            rec.log_event(f"step {k}")
    assert path.stat().st_size > 1000
    text = _print(path)
    for entity in (
        "/config/resolved",
        "/world/robot/camera/rgb",
        "/world/robot/camera/segmentation",
        "/world/trajectory/odometry",
        "/control/v/commanded",
        "/events",
        "/world/robot/camera",
    ):
        assert entity in text, entity
    verify = subprocess.run([RERUN, "rrd", "verify", str(path)], capture_output=True, text=True, timeout=60)
    assert verify.returncode == 0, verify.stderr


def test_killed_run_leaves_a_readable_recording(tmp_path):
    path = tmp_path / "killed.rrd"
    script = textwrap.dedent(
        f"""
        import os, signal
        import numpy as np
        from robot_nav.viz import RunRecorder
        rec = RunRecorder({str(path)!r}, config={{"k": 1}})
        for k in range(30):
            rec.set_time(k, 0.1 * k)
            rec.log_scalar("metrics/step", k)
            if k == 20:
                os.kill(os.getpid(), signal.SIGKILL)  # no close(), no footer
        """
    )
    proc = subprocess.run([sys.executable, "-c", script], capture_output=True, timeout=60)
    assert proc.returncode == -9
    text = _print(path)
    # steps 0..19 were flushed when step 20 started
    assert "/metrics/step" in text and "/config/resolved" in text
    rows = [line for line in text.splitlines() if "/metrics/step" in line]
    n = sum(int(line.split(" with ")[1].split(" rows")[0]) for line in rows)
    assert n >= 20, rows


def test_bad_flush_every_is_rejected(tmp_path):
    with pytest.raises(RobotNavError, match="flush_every"):
        RunRecorder(tmp_path / "x.rrd", flush_every=-1)


def test_to_jsonable_handles_configs():
    from dataclasses import dataclass
    from pathlib import Path

    @dataclass(frozen=True)
    class C:
        a: float = float("nan")
        p: Path = Path("/x")
        t: tuple = (1, np.float32(2.5))

    assert json.loads(json.dumps(to_jsonable(C()))) == {"a": None, "p": "/x", "t": [1, 2.5]}
