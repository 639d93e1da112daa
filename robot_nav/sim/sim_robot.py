"""`SimRobot`: the PyBullet implementation of the `Robot` interface (DIRECT mode, one client per robot).

    python -c "from robot_nav.sim import SimRobot, build_test_room; from robot_nav.robot.spec import \
load_robot_spec; r = SimRobot(load_robot_spec(), build_test_room()); o = r.reset(); print(o.rgb.shape)"

Pipeline of one `apply(action)` (each stage is its own method, so fault injection and a safety guard can wrap
one stage without touching the others):

    _limit(action) -> VelocityProfile                 Limiter (Ruckig), stateful
    _execute(profile) -> profile actually sent        per sample: wheel targets (kinematics), clamped to
                                                      wheel_speed_max, VELOCITY_CONTROL at URDF effort;
                                                      fixed-rate physics; encoders -> odometry; contacts

Observations come from `_render()` (ER_TINY_RENDERER, CPU only): RGB uint8, metric z-depth float32 (no return
within `far` -> 0, see `Observation`), instance segmentation (ground truth only). Time is sim time: it starts
at 0 when the client connects and only ever grows (reset does not rewind it).
"""

from __future__ import annotations

import dataclasses
import math
from typing import TYPE_CHECKING, Any

import numpy as np
import pybullet as p

from robot_nav.errors import RobotNavError, URDFError
from robot_nav.robot.interface import Robot
from robot_nav.robot.types import Action, GroundTruth, Observation, Pose2D, VelocityProfile
from robot_nav.scenes.types import BuiltScene
from robot_nav.sim.config import SimConfig
from robot_nav.sim.faults import OBSTACLE_AHEAD_M, OBSTACLE_SIZE_M, FaultInjector
from robot_nav.sim.odometry import WheelOdometry
from robot_nav.sim.scene_loader import LoadedScene, load_scene

if TYPE_CHECKING:  # the robot room's types; imported lazily at run time
    from robot_nav.robot.spec import RobotSpec

_WHEEL_TOL = 1e-6  # [-] relative tolerance before a wheel target counts as exceeding wheel_speed_max


def _quat_to_yaw(q: tuple[float, float, float, float]) -> float:
    x, y, z, w = q
    return math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


def _pose_matrix(pos, quat) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = np.asarray(p.getMatrixFromQuaternion(quat), dtype=np.float64).reshape(3, 3)
    T[:3, 3] = pos
    return T


def projection_from_intrinsics(intr) -> list[float]:
    """OpenGL projection matrix (PyBullet's column-major 16 floats) of pinhole intrinsics.

    Pixel (u, v) centres are at integer coordinates (u = fx X/Z + cx), so the image's left edge is u = -0.5.
    """
    n, f = float(intr.near), float(intr.far)
    left = n * (-0.5 - intr.cx) / intr.fx
    right = n * (intr.width - 0.5 - intr.cx) / intr.fx
    top = n * (intr.cy + 0.5) / intr.fy
    bottom = -n * (intr.height - 0.5 - intr.cy) / intr.fy
    return list(p.computeProjectionMatrix(left, right, bottom, top, n, f))


def linearize_depth(buffer: np.ndarray, near: float, far: float) -> np.ndarray:
    """OpenGL depth buffer in [0, 1] -> metric z-depth [m] float32; no return (buffer ~ 1, past far) -> 0."""
    buf = np.asarray(buffer, dtype=np.float64)
    z = far * near / (far - (far - near) * buf)
    z[buf >= 1.0 - 1e-7] = 0.0
    return z.astype(np.float32)


class SimRobot(Robot):
    """A differential-drive robot from any URDF (via `RobotSpec`) in a PyBullet scene."""

    def __init__(
        self,
        spec: RobotSpec,
        scene: BuiltScene,
        config: SimConfig | None = None,
        limiter: Any | None = None,
    ) -> None:
        self.spec = spec
        self.scene = scene
        self.config = config or SimConfig()
        self._limiter = limiter
        self._client: int | None = None
        self.body_id = -1
        self.loaded_scene: LoadedScene | None = None
        self._steps = 0  # physics steps since connect (the sim clock)
        self._resets = 0
        self._time_debt = 0.0  # [s] fractional physics step carried between apply() calls
        self._frame_step = -1
        self._frame: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None
        self.collisions = 0
        self.collision_events: list[tuple[float, str]] = []  # (stamp [s], scene body name)
        self._last_contact: dict[int, float] = {}
        self.odom_origin = Pose2D(0.0, 0.0, 0.0)
        self.wheel_clamps = 0  # samples whose wheel target had to be clamped to wheel_speed_max
        self.max_wheel_target = 0.0  # [rad/s] largest |wheel velocity target| sent since reset
        self.max_wheel_measured = 0.0  # [rad/s] largest |measured wheel joint velocity| since reset
        self._odom = WheelOdometry(spec.wheel_radius, spec.track_width, self.config)
        # fault injection (robot_nav.sim.faults): hooks in _execute, _step_physics's encoders, observe, apply
        self.faults = FaultInjector(self.config.faults, spec, self.config.control_dt, self.config.physics_hz)
        self._fault_bodies: dict[int, str] = {}  # pybullet body id -> name of bodies spawned by faults
        self._faulted_step = -1
        self._faulted: tuple[np.ndarray, np.ndarray, bool] | None = None

    # ------------------------------------------------------------------ lifecycle
    @property
    def client_id(self) -> int:
        if self._client is None:
            raise RobotNavError("SimRobot is not connected (call connect() or use it as a context manager)")
        return self._client

    @property
    def is_connected(self) -> bool:
        return self._client is not None

    @property
    def sim_time(self) -> float:  # [s]
        return self._steps / self.config.physics_hz

    def connect(self) -> None:
        if self._client is not None:
            return
        cid = p.connect(p.DIRECT)
        if cid < 0:
            raise RobotNavError("cannot start a PyBullet DIRECT client")
        self._client = cid
        try:
            cfg = self.config
            p.resetSimulation(physicsClientId=cid)
            p.setGravity(0.0, 0.0, -cfg.gravity, physicsClientId=cid)
            p.setPhysicsEngineParameter(
                fixedTimeStep=cfg.physics_dt,
                numSolverIterations=cfg.solver_iterations,
                numSubSteps=0,
                deterministicOverlappingPairs=1,
                physicsClientId=cid,
            )
            self.loaded_scene = load_scene(cid, self.scene, cfg.non_collision_categories)
            self._load_robot()
            if self._limiter is None:
                from robot_nav.robot.limiter import Limiter

                self._limiter = Limiter(self.spec, control_dt=cfg.control_dt)
        except BaseException:
            self.close()
            raise

    def _load_robot(self) -> None:
        """Load the robot through the robot room's PyBullet setup (inertias, wheel dynamics, motors)."""
        from robot_nav.robot import pybullet_setup as setup

        cid = self.client_id
        try:
            self.body_id = setup.load_robot(cid, self.spec)
        except p.error as exc:
            raise URDFError(f"PyBullet cannot load robot URDF {self.spec.sim_urdf_path}: {exc}") from exc
        self._dynamics = setup.WheelDynamics()  # built once: set_wheel_speeds runs at every profile sample
        try:
            self._wheels = setup.apply_wheel_dynamics(cid, self.body_id, self.spec, self._dynamics)
        except RuntimeError as exc:
            raise URDFError(str(exc)) from exc
        self._n_joints = p.getNumJoints(self.body_id, physicsClientId=cid)
        # joint velocity = sign * forward rolling speed of the wheel (URDF axis direction)
        self._signs = tuple(float(s) for s in self.spec.wheel_axis_signs)
        info = p.getDynamicsInfo(self.body_id, -1, physicsClientId=cid)
        self._T_root_com = _pose_matrix(info[3], info[4])
        self._T_com_base = np.linalg.inv(self._T_root_com) @ np.asarray(
            self.spec.T_root_base, dtype=np.float64
        )

    def close(self) -> None:
        if self._client is not None:
            try:
                p.disconnect(physicsClientId=self._client)
            except p.error:
                pass
            self._client = None
            self.body_id = -1

    def __del__(self) -> None:  # free the native client if the owner forgot close()
        try:
            self.close()
        except Exception:
            pass

    # ------------------------------------------------------------------ reset / poses
    def base_pose_3d(self) -> np.ndarray:
        """(4, 4) pose of the base frame (spec.base_frame) in map (ground truth, sim only)."""
        pos, orn = p.getBasePositionAndOrientation(self.body_id, physicsClientId=self.client_id)
        return _pose_matrix(pos, orn) @ self._T_com_base

    def _gt_pose(self) -> Pose2D:
        T = self.base_pose_3d()
        return Pose2D(float(T[0, 3]), float(T[1, 3]), math.atan2(T[1, 0], T[0, 0]))

    def _place(self, pose: Pose2D) -> None:
        """Put spec.base_frame at `pose`, the URDF root on the floor (z = 0), joints and velocities zeroed.

        PyBullet's base pose is the root's centre-of-mass frame, whose orientation is the principal axes of
        the URDF inertia (rotated when the inertia has off-diagonal terms), so the full rotation is used.
        """
        from scipy.spatial.transform import Rotation

        cid, body = self.client_id, self.body_id
        c, s = math.cos(pose.yaw), math.sin(pose.yaw)
        T_w_base = np.array(
            [[c, -s, 0, pose.x], [s, c, 0, pose.y], [0, 0, 1, 0], [0, 0, 0, 1]], dtype=np.float64
        )
        T_w_root = T_w_base @ np.linalg.inv(np.asarray(self.spec.T_root_base, dtype=np.float64))
        T_w_root[2, 3] = 0.0
        T_w_com = T_w_root @ self._T_root_com
        quat = Rotation.from_matrix(T_w_com[:3, :3]).as_quat()  # (x, y, z, w)
        p.resetBasePositionAndOrientation(body, T_w_com[:3, 3].tolist(), quat.tolist(), physicsClientId=cid)
        p.resetBaseVelocity(body, [0, 0, 0], [0, 0, 0], physicsClientId=cid)
        for j in range(self._n_joints):
            p.resetJointState(body, j, 0.0, 0.0, physicsClientId=cid)
        # a URDF whose root is above the bottom of its wheels would start inside the floor: lift it
        zmin = min(p.getAABB(body, j, physicsClientId=cid)[0][2] for j in range(-1, self._n_joints))
        if zmin < -0.01:
            pos, orn = p.getBasePositionAndOrientation(body, physicsClientId=cid)
            p.resetBasePositionAndOrientation(body, [pos[0], pos[1], pos[2] - zmin], orn, physicsClientId=cid)

    def reset(self, pose: Pose2D | None = None, seed: int | None = None) -> Observation:
        """Place the robot at `pose` (map; default: the scene's start hint), let it settle, zero odometry."""
        if self._client is None:
            self.connect()
        if pose is None:
            hint = self.scene.start_hint or (0.0, 0.0, 0.0)
            pose = Pose2D(*hint)
        for name, value in (("x", pose.x), ("y", pose.y), ("yaw", pose.yaw)):
            if not math.isfinite(value):
                raise RobotNavError(f"reset pose {name} must be finite, got {value!r}")
        self._place(pose)
        self._hold_wheels(0.0, 0.0)
        for _ in range(round(self.config.settle_time * self.config.physics_hz)):
            self._step_physics(track_contacts=False)
        if seed is None:
            seed = int(np.random.SeedSequence([self.config.seed, self._resets]).generate_state(1)[0])
        self._resets += 1
        for body in list(self._fault_bodies):  # a fault's obstacle belongs to one episode
            p.removeBody(body, physicsClientId=self.client_id)
        self._fault_bodies = {}
        self.faults.reset(seed, self._wheel_angles())
        self._faulted_step, self._faulted = -1, None
        self._odom.reset(*self._wheel_angles(), seed=seed)
        self._limiter.reset(0.0, 0.0)
        self.odom_origin = self._gt_pose()
        self.collisions = 0
        self.collision_events = []
        self._last_contact = {b: self.sim_time for b in self._touching()}
        self.wheel_clamps = 0
        self.max_wheel_target = 0.0
        self.max_wheel_measured = 0.0
        self._time_debt = 0.0
        return self.observe()

    # ------------------------------------------------------------------ actuation
    def _wheel_states(self) -> tuple[float, float, float, float]:
        """Encoder readings: forward rolling angle [rad] and speed [rad/s] of (left, right)."""
        st = p.getJointStates(self.body_id, list(self._wheels), physicsClientId=self.client_id)
        sl, sr = self._signs
        return sl * st[0][0], sr * st[1][0], sl * st[0][1], sr * st[1][1]

    def _wheel_angles(self) -> tuple[float, float]:
        al, ar, _, _ = self._wheel_states()
        return al, ar

    def _hold_wheels(
        self, w_left: float, w_right: float, effort_scale: tuple[float, float] = (1.0, 1.0)
    ) -> None:
        """Velocity targets [rad/s] of forward wheel rolling speed (VELOCITY_CONTROL at the effort limit,
        times `effort_scale` per wheel: only the weak-wheel fault scales it)."""
        from robot_nav.robot.pybullet_setup import set_wheel_speeds, wheel_effort

        if effort_scale != (1.0, 1.0):
            effort = wheel_effort(self.spec, self._dynamics)
            sl, sr = self.spec.wheel_axis_signs
            p.setJointMotorControlArray(
                self.body_id,
                list(self._wheels),
                p.VELOCITY_CONTROL,
                targetVelocities=[sl * float(w_left), sr * float(w_right)],
                forces=[effort * effort_scale[0], effort * effort_scale[1]],
                physicsClientId=self.client_id,
            )
            return
        set_wheel_speeds(
            self.client_id, self.body_id, self.spec, self._wheels, w_left, w_right, self._dynamics
        )

    def _touching(self) -> set[int]:
        assert self.loaded_scene is not None
        quiet = self.loaded_scene.non_collision_body_ids
        d = self.config.contact_distance
        return {
            c[2]
            for c in p.getContactPoints(bodyA=self.body_id, physicsClientId=self.client_id)
            if c[2] != self.body_id and c[2] not in quiet and c[8] < d
        }

    def _step_physics(self, track_contacts: bool = True) -> None:
        p.stepSimulation(physicsClientId=self.client_id)
        self._steps += 1
        if track_contacts:
            now = self.sim_time
            for b in self._touching():
                last = self._last_contact.get(b)
                if (
                    last is None
                    or now - last > self.config.collision_release_time + 0.5 / self.config.physics_hz
                ):
                    self.collisions += 1
                    inst = self.loaded_scene.instance_of_body(b) if self.loaded_scene else -1
                    name = self._fault_bodies.get(b) or self.loaded_scene.instance_names.get(inst, str(b))
                    self.collision_events.append((now, name))
                self._last_contact[b] = now

    def _limit(self, action: Action) -> VelocityProfile:
        return self._limiter.step(action)

    def _wheel_targets(self, profile: VelocityProfile) -> tuple[np.ndarray, np.ndarray]:
        from robot_nav.robot.kinematics import wheel_speeds

        wl, wr = wheel_speeds(
            np.asarray(profile.v, np.float64), np.asarray(profile.omega, np.float64), self.spec
        )
        return np.asarray(wl, np.float64).reshape(-1), np.asarray(wr, np.float64).reshape(-1)

    def _execute(self, profile: VelocityProfile) -> VelocityProfile:
        wmax = float(self.spec.wheel_speed_max)
        wl, wr = self._wheel_targets(profile)
        over = (np.abs(wl) > wmax * (1 + _WHEEL_TOL)) | (np.abs(wr) > wmax * (1 + _WHEEL_TOL))
        self.wheel_clamps += int(over.sum())
        wl = np.clip(wl, -wmax, wmax)
        wr = np.clip(wr, -wmax, wmax)
        if profile.n:
            self.max_wheel_target = max(
                self.max_wheel_target, float(np.abs(wl).max()), float(np.abs(wr).max())
            )
        hz = self.config.physics_hz
        faults = self.faults
        # timing jitter: the step runs longer/shorter than planned (the motors hold the last sample)
        duration = faults.step_duration(profile.duration) if faults.active else profile.duration
        self._time_debt += duration * hz
        n_steps = math.floor(self._time_debt + 1e-9)
        self._time_debt -= n_steps
        current = -1
        for k in range(n_steps):
            i = min(int((k + 0.5) / hz / profile.dt), profile.n - 1) if profile.n else -1
            if faults.active:  # latency / dead band / saturation / weak or stuck wheel act on the plant
                ml, mr, el, er = (
                    faults.motor(float(wl[i]), float(wr[i])) if i >= 0 else faults.motor(0.0, 0.0)
                )
                self._hold_wheels(ml, mr, (el, er))
            elif i != current:
                current = i
                self._hold_wheels(float(wl[i]), float(wr[i])) if i >= 0 else self._hold_wheels(0.0, 0.0)
            self._step_physics()
            al, ar, vl, vr = self._wheel_states()
            if faults.active:  # odometry drift / slip bursts: what the encoders report
                al, ar = faults.encoders(al, ar, self.sim_time)
            self._odom.update(al, ar, 1.0 / hz)
            self.max_wheel_measured = max(self.max_wheel_measured, abs(vl), abs(vr))
        if over.any():  # what was sent: the body twist of the clamped wheel speeds
            from robot_nav.robot.kinematics import body_twist

            v, omega = body_twist(wl, wr, self.spec)
            return dataclasses.replace(
                profile, v=np.asarray(v), omega=np.asarray(omega), wheel_left=wl, wheel_right=wr
            )
        return dataclasses.replace(profile, wheel_left=wl, wheel_right=wr)

    def apply(self, action: Action) -> VelocityProfile:
        """Limit `action`, execute it for kappa * control_dt of sim time, return the profile actually sent."""
        if self._client is None:
            raise RobotNavError("SimRobot.apply before connect()/reset()")
        sent = self._execute(self._limit(action))
        if self.faults.active and self.faults.obstacle_due():
            self._spawn_obstacle()
        return sent

    def execute(self, profile: VelocityProfile) -> VelocityProfile:
        """Execute an already limited profile on the motors, without this robot's limiter: what a base
        controller does with the `cmd_vel` samples it receives (the served simulator's path,
        robot_nav.drivers.serve_sim). The same execution as `apply` after its limiter: wheel targets clamped
        to wheel_speed_max, faults acting; returns the profile actually sent."""
        if self._client is None:
            raise RobotNavError("SimRobot.execute before connect()/reset()")
        for name in ("v", "omega"):
            if not np.all(np.isfinite(np.asarray(getattr(profile, name), dtype=np.float64))):
                raise RobotNavError(f"SimRobot.execute: profile.{name} has non-finite samples")
        sent = self._execute(profile)
        if self.faults.active and self.faults.obstacle_due():
            self._spawn_obstacle()
        return sent

    def execute_twist(self, v: float, omega: float, duration: float) -> tuple[float, float]:
        """Hold the body twist (v [m/s], omega [rad/s]) for `duration` [s] of sim time through `execute`;
        returns the (v, omega) actually sent after clamping."""
        for name, value in (("v", v), ("omega", omega), ("duration", duration)):
            if not math.isfinite(value):
                raise RobotNavError(f"execute_twist {name} must be finite, got {value!r}")
        if duration <= 0.0:
            return 0.0, 0.0
        one = np.zeros(1, dtype=np.float64)
        held = VelocityProfile(
            dt=float(duration),
            v=np.array([v], dtype=np.float64),
            omega=np.array([omega], dtype=np.float64),
            accel=one,
            alpha=one,
            jerk=one,
            jerk_omega=one,
            wheel_left=one,
            wheel_right=one,
            commanded_v=float(v),
            commanded_omega=float(omega),
        )
        sent = self.execute(held)
        return float(sent.v[0]), float(sent.omega[0])

    def _spawn_obstacle(self) -> int:
        """The `late_obstacle` fault: a static chair-sized box OBSTACLE_AHEAD_M ahead of base_link."""
        cid = self.client_id
        pose = self._gt_pose()
        half = [0.5 * e for e in OBSTACLE_SIZE_M]
        x = pose.x + OBSTACLE_AHEAD_M * math.cos(pose.yaw)
        y = pose.y + OBSTACLE_AHEAD_M * math.sin(pose.yaw)
        col = p.createCollisionShape(p.GEOM_BOX, halfExtents=half, physicsClientId=cid)
        vis = p.createVisualShape(
            p.GEOM_BOX, halfExtents=half, rgbaColor=[0.55, 0.35, 0.2, 1], physicsClientId=cid
        )
        quat = p.getQuaternionFromEuler([0.0, 0.0, pose.yaw])
        body = p.createMultiBody(0.0, col, vis, [x, y, half[2]], quat, physicsClientId=cid)
        self._fault_bodies[body] = "late_obstacle"
        self._frame_step = self._faulted_step = -1  # the world changed: render again
        return body

    # ------------------------------------------------------------------ sensing
    def camera_pose(self) -> np.ndarray:
        """(4, 4) pose of the camera optical frame in map (ground truth)."""
        return self.base_pose_3d() @ np.asarray(self.spec.T_base_camera, dtype=np.float64)

    def _render(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        if self._frame_step == self._steps and self._frame is not None:
            return self._frame
        rgb, depth, seg = self._render_camera(self.camera_pose(), self.config.render_segmentation)
        if self.config.render_segmentation:
            assert self.loaded_scene is not None
            inst = self.loaded_scene.instances_from_mask(seg)
        else:
            inst = np.full(depth.shape, -1, dtype=np.int32)
        self._frame = (rgb, depth, inst)
        self._frame_step = self._steps
        return self._frame

    def _render_camera(
        self, T_map_camera: np.ndarray, segmentation: bool = False
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """RGB uint8, metric z-depth float32 and the raw segmentation buffer of the robot's camera (spec
        intrinsics) with its optical frame at `T_map_camera` (4, 4)."""
        intr = self.spec.intrinsics
        T = np.asarray(T_map_camera, dtype=np.float64)
        eye = T[:3, 3]
        view = p.computeViewMatrix(eye.tolist(), (eye + T[:3, 2]).tolist(), (-T[:3, 1]).tolist())
        flags = 0 if segmentation else p.ER_NO_SEGMENTATION_MASK
        _, _, rgba, depth_buf, seg = p.getCameraImage(
            intr.width,
            intr.height,
            viewMatrix=view,
            projectionMatrix=projection_from_intrinsics(intr),
            renderer=p.ER_TINY_RENDERER,
            flags=flags,
            physicsClientId=self.client_id,
        )
        h, w = intr.height, intr.width
        rgb = np.ascontiguousarray(np.asarray(rgba, dtype=np.uint8).reshape(h, w, 4)[:, :, :3])
        depth = linearize_depth(np.asarray(depth_buf).reshape(h, w), intr.near, intr.far)
        return rgb, depth, np.asarray(seg).reshape(h, w)

    def render_at(self, pose: Pose2D) -> tuple[np.ndarray, np.ndarray]:
        """What the camera would see with base_link at `pose` (map frame, level, on the floor):
        (RGB (H, W, 3) uint8, z-depth (H, W) float32 [m], 0 = no return), without faults. Sim-only ground
        truth: nothing moves, no physics step runs, the cached observation frame is untouched (the robot's
        own body stays where it is and is drawn if the camera looks at it)."""
        if self._client is None:
            raise RobotNavError("SimRobot.render_at before connect() or after close()")
        for name, value in (("x", pose.x), ("y", pose.y), ("yaw", pose.yaw)):
            if not math.isfinite(value):
                raise RobotNavError(f"render_at pose {name} must be finite, got {value!r}")
        c, s_ = math.cos(pose.yaw), math.sin(pose.yaw)
        z = float(self.base_pose_3d()[2, 3])  # base_link's height now (the floor)
        T_map_base = np.array([[c, -s_, 0, pose.x], [s_, c, 0, pose.y], [0, 0, 1, z], [0, 0, 0, 1]])
        rgb, depth, _ = self._render_camera(
            T_map_base @ np.asarray(self.spec.T_base_camera, dtype=np.float64)
        )
        return rgb, depth

    def _sensor_frame(self) -> tuple[np.ndarray, np.ndarray, bool]:
        """The rendered frame as the (possibly faulty) camera delivers it, once per physics step."""
        rgb, depth, _ = self._render()
        if not self.faults.active:
            return rgb, depth, True
        if self._faulted_step != self._steps or self._faulted is None:
            self._faulted = self.faults.camera(rgb, depth)
            self._faulted_step = self._steps
        return self._faulted

    def observe(self) -> Observation:
        if self._client is None:  # never serve a cached frame from a closed client
            raise RobotNavError("SimRobot.observe before connect() or after close()")
        rgb, depth, frame_ok = self._sensor_frame()
        v, omega = self._odom.velocity
        return Observation(
            stamp=self.sim_time,
            rgb=rgb,
            depth=depth,
            odom=self._odom.pose,
            odom_v=v,
            odom_omega=omega,
            intrinsics=self.spec.intrinsics,
            T_base_camera=np.asarray(self.spec.T_base_camera, dtype=np.float64),
            frame_ok=frame_ok,
        )

    def odometry(self) -> tuple[Pose2D, float, float]:
        """The encoders' odometry now, without rendering: (pose in odom, v [m/s], omega [rad/s])."""
        v, omega = self._odom.velocity
        return self._odom.pose, float(v), float(omega)

    def ground_truth(self) -> GroundTruth:
        """Sim-only truth: base_link pose in map, instance segmentation of the current frame, collisions."""
        _, _, inst = self._render()
        assert self.loaded_scene is not None
        return GroundTruth(
            stamp=self.sim_time,
            pose=self._gt_pose(),
            segmentation=inst,
            instance_categories=dict(self.loaded_scene.instance_categories),
            collisions=self.collisions,
        )

    def ground_truth_pose(self) -> Pose2D:
        """Sim-only base_link pose in map, without rendering (cheaper than `ground_truth()` when only the
        pose is needed)."""
        return self._gt_pose()

    def odometry_in_map(self) -> Pose2D:
        """The odometry pose mapped into the map frame through the ground-truth pose at reset."""
        return self.odom_origin.compose(self._odom.pose)

    def odometry_error(self) -> float:
        """[m] |odometry - ground truth| in position (both in map, through the reset pose)."""
        return self.pose_estimate_error(self._odom.pose)[0]

    def pose_estimate_error(self, estimate: Pose2D) -> tuple[float, float]:
        """([m] position, [rad] heading wrapped to [0, pi]) error of an odom-frame pose estimate (e.g. the
        agent's scan-matched pose) against the ground truth, both in map through the reset pose."""
        a, b = self.odom_origin.compose(estimate), self._gt_pose()
        dyaw = math.atan2(math.sin(a.yaw - b.yaw), math.cos(a.yaw - b.yaw))
        return math.hypot(a.x - b.x, a.y - b.y), abs(dyaw)

    def odometry_heading_error(self) -> float:
        """[rad] |odometry yaw - ground-truth yaw| wrapped to [0, pi] (both in map, through the reset pose).
        Wheel slip in contact turns the odometry without the body (or the body without it): the map then
        integrates depth at the wrong heading, which the position error alone does not show."""
        return self.pose_estimate_error(self._odom.pose)[1]
