"""Safety guard: zones and rules on synthetic depth, braking-distance soundness, closed loop in the sim."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from robot_nav.errors import ConfigError
from robot_nav.robot.guard import GuardConfig, GuardedRobot, SafetyGuard
from robot_nav.robot.limiter import Limiter
from robot_nav.robot.spec import load_robot_spec
from robot_nav.robot.types import Action, Observation, Pose2D


@pytest.fixture(scope="module")
def spec():
    return load_robot_spec()


ORIGIN = Pose2D(0.0, 0.0, 0.0)


def wall_obs(spec, wall_x: float | None, odom: Pose2D = ORIGIN, frame_ok: bool = True) -> Observation:
    """Exact depth of a vertical wall at base x = wall_x (None: no wall) above a floor at z = 0."""
    intr = spec.intrinsics
    T = np.asarray(spec.T_base_camera, dtype=np.float64)
    v, u = np.mgrid[0 : intr.height, 0 : intr.width]
    d_cam = np.stack([(u - intr.cx) / intr.fx, (v - intr.cy) / intr.fy, np.ones(u.shape)], axis=-1)
    d = d_cam @ T[:3, :3].T  # (H, W, 3) ray directions in base_link, optical z = 1
    t = T[:3, 3]
    s_floor = np.where(d[..., 2] < 0, -t[2] / np.minimum(d[..., 2], -1e-12), np.inf)
    s_wall = (
        np.inf
        if wall_x is None
        else np.where(d[..., 0] > 0, (wall_x - t[0]) / np.maximum(d[..., 0], 1e-12), np.inf)
    )
    s = np.minimum(s_floor, s_wall)
    depth = np.where(np.isfinite(s) & (s <= intr.far), s, 0.0).astype(np.float32)
    rgb = np.zeros((intr.height, intr.width, 3), np.uint8)
    return Observation(0.0, rgb, depth, odom, 0.0, 0.0, intr, T, frame_ok)


def make_guard(spec, **cfg) -> SafetyGuard:
    return SafetyGuard.for_spec(spec, 0.1, GuardConfig(**cfg))


def test_clearance_of_a_wall(spec):
    guard = make_guard(spec)
    for x in (0.6, 1.0, 2.5):
        assert guard.measure_clearance(wall_obs(spec, x)) == pytest.approx(
            x - spec.footprint_radius, abs=0.01
        )
    assert guard.measure_clearance(wall_obs(spec, None)) == math.inf  # the floor is not an obstacle


def test_zones_stop_slow_and_pass(spec):
    full = Action(spec.v_max * 0.1, 0.0, 0.2)
    far = make_guard(spec).filter(full, wall_obs(spec, 4.0))
    assert far.scale == 1.0 and far.action == full and not far.intervened
    mid = make_guard(spec).filter(full, wall_obs(spec, spec.footprint_radius + 0.5))
    assert 0.0 < mid.scale < 1.0 and mid.reason in ("slowdown", "braking", "ttc")
    assert mid.action.dx == pytest.approx(full.dx * mid.scale) and mid.action.dtheta == full.dtheta
    guard = make_guard(spec)
    near = guard.filter(full, wall_obs(spec, spec.footprint_radius + 0.1))
    assert near.scale == 0.0 and near.reason == "stop"
    assert near.action.dx == 0.0 and near.action.dtheta == full.dtheta  # turning away stays possible
    assert guard.stats.interventions == 1 and guard.stats.stops == 1
    # reversing and STOP are not touched
    back = make_guard(spec).filter(Action(-0.03, 0.0, 0.0), wall_obs(spec, spec.footprint_radius + 0.05))
    assert back.scale == 1.0
    assert make_guard(spec).filter(Action.make_stop(), wall_obs(spec, 0.3)).action.stop


def test_disabled_guard_passes_everything(spec):
    d = make_guard(spec, enabled=False).filter(Action(0.06, 0, 0), wall_obs(spec, 0.3))
    assert d.scale == 1.0 and not d.intervened


@pytest.mark.parametrize("clearance", [0.3, 0.5, 1.0, 2.0])
def test_braking_rule_is_sound(spec, clearance):
    """From the guard's safe speed, the limiter's own maximum braking stops inside the free distance."""
    guard = make_guard(spec)
    v = min(guard.safe_speed(clearance), spec.v_max)
    lim = Limiter(spec, control_dt=0.1)
    for _ in range(40):  # reach v
        lim.step(Action(v * 0.1, 0.0, 0.0))
    dist = 0.0
    p = lim.step(Action(v * 0.1, 0.0, 0.0))  # one more control period of reaction
    dist += float(np.sum(p.v) * p.dt)
    p = lim.stop_profile()
    dist += float(np.sum(p.v) * p.dt)
    assert dist <= clearance - guard.config.stop_distance + 1e-3


def test_memory_covers_dropped_frames_and_low_obstacles(spec):
    guard = make_guard(spec)
    fwd = Action(0.03, 0.0, 0.0)
    guard.filter(fwd, wall_obs(spec, 1.0))
    # the obstacle leaves the view (no wall in the image) but the robot drove 0.45 m towards it
    d = guard.filter(fwd, wall_obs(spec, None, Pose2D(0.45, 0.0, 0.0)))
    assert not d.measured and d.clearance == pytest.approx(1.0 - spec.footprint_radius - 0.45, abs=0.01)
    d = guard.filter(fwd, wall_obs(spec, None, Pose2D(0.5, 0.0, 0.0), frame_ok=False))
    assert d.scale < 1.0
    # after turning away, the memory no longer applies
    d = guard.filter(fwd, wall_obs(spec, None, Pose2D(0.5, 0.0, 1.0)))
    assert d.clearance == math.inf and d.scale == 1.0


def test_config_validation():
    with pytest.raises(ConfigError, match="slowdown_distance"):
        GuardConfig(stop_distance=1.0, slowdown_distance=0.5)
    with pytest.raises(ConfigError, match="stride"):
        GuardConfig(stride=0)
    with pytest.raises(ConfigError, match="ttc_min"):
        GuardConfig(ttc_min=float("nan"))


# ------------------------------------------------------------------------------------------------ closed loop
class _Events:
    def __init__(self):
        self.events: list[tuple[str, str]] = []

    def log_event(self, text: str, level: str = "INFO") -> None:
        self.events.append((level, text))


@pytest.mark.parametrize("fault", ["", "late_obstacle=5"])
def test_straight_at_a_wall_guard_prevents_the_collision(spec, fault):
    from robot_nav.sim import SimConfig, SimRobot, build_test_room
    from robot_nav.sim.faults import parse_faults

    room = build_test_room()  # start hint faces the partition wall 2.5 m ahead
    cfg = SimConfig.noiseless(faults=parse_faults(fault) if fault else ())
    full = Action(spec.v_max * 0.1, 0.0, 0.0)
    with SimRobot(spec, room, cfg) as bare:
        bare.reset()
        for _ in range(60):
            bare.apply(full)
        assert bare.collisions >= 1
    events = _Events()
    with GuardedRobot(SimRobot(spec, room, cfg), spec, recorder=events) as robot:
        robot.reset()
        for _ in range(60):
            robot.apply(full)
        assert robot.collisions == 0
        assert robot.stats.interventions > 0 and len(events.events) == robot.stats.interventions
        assert robot.stats.min_clearance >= 0.1
        assert all("guard" in text for _, text in events.events)


def test_drive_json_reports_guard_interventions(tmp_path, monkeypatch):
    import robot_nav.cli
    from robot_nav.cli import main

    monkeypatch.setattr(robot_nav.cli, "_COMMAND_MODULES", ("robot_nav.sim.cli",))
    actions = tmp_path / "a.jsonl"
    actions.write_text("\n".join(['{"dx": 0.06, "dy": 0, "dtheta": 0}'] * 45) + "\n")
    for flag in ("--guard", "--no-guard"):
        out = tmp_path / f"d{flag}.json"
        assert main(["drive", "--actions", str(actions), flag, "--noiseless", "--json", str(out)]) == 0
        res = json.loads(out.read_text())
        if flag == "--guard":
            assert res["guard_interventions"] > 0 and res["collisions"] == 0 and res["violations"] == 0
        else:
            assert res["guard_interventions"] is None and res["collisions"] >= 1
