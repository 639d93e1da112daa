"""`RunRecorder`: writes a Rerun recording (.rrd) of a run; used by every command that writes one.

    robot-nav drive --random 50 --rrd drive.rrd && rerun drive.rrd

The file is opened *before* anything is logged (`RecordingStream.save`), so data streams to disk as it is
logged, and `set_time` flushes every `flush_every` steps: a run killed midway (even with SIGKILL) leaves an
.rrd that `rerun` and `rerun rrd print` read up to the last flushed step. Such a file has no footer, so
`rerun rrd verify` complains about exactly that; a closed recording verifies cleanly. Entity layout:

    config/<name>                   resolved config as JSON text (static)
    world/scene/<body>              scene meshes (static)
    world/robot                     ground-truth base pose (map frame)
    world/robot/camera              T_base_camera (static) + pinhole (optical frame, RDF)
    world/robot/camera/{rgb,depth,segmentation}
    world/odometry                  odometry pose, mapped into map through the pose at reset
    world/estimate                  the agent's own pose estimate (log_estimate; scan-matched odometry)
    world/trajectory/{ground_truth,odometry,estimate}
    control/{v,omega}/{commanded,limited}, control/wheels/{left,right}, metrics/*
    events                          text events (collisions, resets, errors)

Timelines: `step` (sequence: decision step) and `sim_time` (duration [s]). Rerun is imported lazily.
"""

from __future__ import annotations

import colorsys
import json
import math
from collections.abc import Iterable, Mapping
from pathlib import Path
from types import TracebackType
from typing import Any

import numpy as np

from robot_nav.errors import RobotNavError
from robot_nav.robot.types import CameraIntrinsics, GroundTruth, Observation, Pose2D, VelocityProfile
from robot_nav.viz.jsonable import to_jsonable

_MAX_TRAJ = 2000  # [points] trajectories are decimated to at most this many points per log call


def import_rerun() -> Any:
    """Import rerun-sdk, or raise a clear `RobotNavError` if it is not installed."""
    try:
        import rerun as rr
    except ImportError as exc:  # pragma: no cover - depends on the environment
        raise RobotNavError(
            "writing an .rrd needs the Rerun SDK: pip install 'rerun-sdk>=0.24' (or drop --rrd)"
        ) from exc
    return rr


def category_color(index: int) -> tuple[int, int, int]:
    """A distinct, deterministic RGB colour for class index `index` (golden-ratio hue walk)."""
    h = (index * 0.618033988749895) % 1.0
    r, g, b = colorsys.hsv_to_rgb(h, 0.65, 0.95)
    return int(r * 255), int(g * 255), int(b * 255)


def _yaw_quat(yaw: float) -> list[float]:  # xyzw
    return [0.0, 0.0, math.sin(yaw / 2.0), math.cos(yaw / 2.0)]


def _decimate(points: list[list[float]]) -> np.ndarray:
    arr = np.asarray(points, dtype=np.float32).reshape(-1, 3)
    if len(arr) > _MAX_TRAJ:
        idx = np.linspace(0, len(arr) - 1, _MAX_TRAJ).round().astype(int)
        arr = arr[idx]
    return arr


def default_blueprint() -> Any:
    """The default viewer layout: 3D world | camera streams | control plots and events."""
    rr = import_rerun()
    rrb = rr.blueprint
    cam = "world/robot/camera"
    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Spatial3DView(name="world", origin="world"),
            rrb.Vertical(
                rrb.Spatial2DView(name="rgb", origin=cam, contents=["$origin/rgb"]),
                rrb.Spatial2DView(name="depth", origin=cam, contents=["$origin/depth"]),
                rrb.Spatial2DView(name="segmentation", origin=cam, contents=["$origin/segmentation"]),
            ),
            rrb.Vertical(
                rrb.TimeSeriesView(name="v [m/s]", origin="control/v"),
                rrb.TimeSeriesView(name="omega [rad/s]", origin="control/omega"),
                rrb.TimeSeriesView(name="wheels [rad/s]", origin="control/wheels"),
                rrb.TextLogView(name="events", origin="events"),
            ),
            column_shares=[2, 1, 1],
        ),
        collapse_panels=True,
    )


class RunRecorder:
    """Streams one run to an .rrd file. Use as a context manager or call `close()`."""

    def __init__(
        self,
        path: str | Path,
        *,
        application_id: str = "robot_nav",
        recording_name: str | None = None,
        config: object | None = None,
        flush_every: int = 1,
    ) -> None:
        """`flush_every` [steps]: push buffered data to the file every this many `set_time` steps, so a killed
        run keeps everything up to the last flushed step (0 = only at close)."""
        if isinstance(flush_every, bool) or not isinstance(flush_every, int) or flush_every < 0:
            raise RobotNavError(f"RunRecorder flush_every must be an int >= 0, got {flush_every!r}")
        self.flush_every = flush_every
        self._last_flush_step: int | None = None
        rr = import_rerun()
        self._rr = rr
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.stream = rr.RecordingStream(application_id)
        try:
            self.stream.save(str(self.path), default_blueprint=default_blueprint())
        except Exception as exc:
            raise RobotNavError(f"cannot write Rerun recording {self.path}: {exc}") from exc
        if recording_name:
            self.stream.send_recording_name(recording_name)
        self._categories: dict[str, int] = {}  # category -> class id (0 = nothing)
        self._traj: dict[str, list[list[float]]] = {"ground_truth": [], "odometry": [], "estimate": []}
        self._closed = False
        self.stream.log("world", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
        for name, color in (("commanded", (160, 160, 160)), ("limited", (30, 120, 230))):
            for q in ("v", "omega"):
                self.stream.log(
                    f"control/{q}/{name}", rr.SeriesLines(colors=[color], names=[name]), static=True
                )
        for side, color in (("left", (220, 80, 60)), ("right", (60, 160, 80))):
            self.stream.log(
                f"control/wheels/{side}", rr.SeriesLines(colors=[color], names=[side]), static=True
            )
        if config is not None:
            self.log_config(config)

    # ------------------------------------------------------------------ static content
    def log_config(self, config: object, name: str = "resolved") -> str:
        """Store a (dataclass) config as JSON text at `config/<name>`; returns the JSON."""
        text = json.dumps(to_jsonable(config), indent=2, sort_keys=True)
        self.stream.log(
            f"config/{name}", self._rr.TextDocument(text, media_type=self._rr.MediaType.TEXT), static=True
        )
        return text

    def log_scene(self, scene: Any) -> None:
        """Log every body of a `BuiltScene` as a static mesh under world/scene/<name> (with its texture)."""
        import trimesh

        rr = self._rr
        for body in scene.bodies:
            mesh = trimesh.load(body.mesh_path, force="mesh", process=False)
            rgba = [round(float(c) * 255) for c in body.rgba]
            extra: dict[str, Any] = {}
            uv = getattr(mesh.visual, "uv", None)
            if body.texture_path is not None and uv is not None and len(uv) == len(mesh.vertices):
                import cv2

                image = cv2.imread(str(body.texture_path), cv2.IMREAD_COLOR)
                if image is not None:  # OBJ uv has v up; Rerun's texture origin is the top-left corner
                    extra["albedo_texture"] = np.ascontiguousarray(image[:, :, ::-1])
                    extra["vertex_texcoords"] = np.column_stack([uv[:, 0], 1.0 - uv[:, 1]]).astype(np.float32)
            self.stream.log(
                f"world/scene/{rr.escape_entity_path_part(body.name)}",
                rr.Mesh3D(
                    vertex_positions=np.asarray(mesh.vertices, dtype=np.float32),
                    triangle_indices=np.asarray(mesh.faces, dtype=np.uint32),
                    vertex_normals=np.asarray(mesh.vertex_normals, dtype=np.float32),
                    albedo_factor=rgba,
                    **extra,
                ),
                static=True,
            )
        self.set_categories(sorted({b.category for b in scene.bodies} | {"floor"}))

    def set_categories(self, categories: Iterable[str]) -> None:
        """Register segmentation categories (class id = order of registration + 1; 0 = nothing)."""
        changed = False
        for c in categories:
            if c not in self._categories:
                self._categories[c] = len(self._categories) + 1
                changed = True
        if changed:
            rr = self._rr
            infos = [rr.AnnotationInfo(id=0, label="none", color=(0, 0, 0))]
            infos += [
                rr.AnnotationInfo(id=i, label=c, color=category_color(i)) for c, i in self._categories.items()
            ]
            self.stream.log("world", rr.AnnotationContext(infos), static=True)

    def log_camera(self, intrinsics: CameraIntrinsics, T_base_camera: np.ndarray) -> None:
        """Static camera extrinsics (optical frame in base_link) and pinhole model."""
        rr = self._rr
        T = np.asarray(T_base_camera, dtype=np.float64)
        self.stream.log(
            "world/robot/camera", rr.Transform3D(translation=T[:3, 3], mat3x3=T[:3, :3]), static=True
        )
        self.stream.log(
            "world/robot/camera",
            rr.Pinhole(
                image_from_camera=intrinsics.matrix(),
                resolution=[intrinsics.width, intrinsics.height],
                camera_xyz=rr.ViewCoordinates.RDF,
                image_plane_distance=0.3,
            ),
            static=True,
        )
        self.stream.log(
            "world/robot/body",
            rr.Arrows3D(origins=[[0, 0, 0.05]], vectors=[[0.3, 0, 0]], colors=[(30, 120, 230)]),
            static=True,
        )
        self.stream.log(
            "world/odometry/body",
            rr.Arrows3D(origins=[[0, 0, 0.05]], vectors=[[0.3, 0, 0]], colors=[(230, 150, 30)]),
            static=True,
        )

    # ------------------------------------------------------------------ per step
    def set_time(self, step: int, stamp: float) -> None:
        """Start logging decision step `step` at sim time `stamp` [s]; flushes the previous steps' data."""
        if self.flush_every and (
            self._last_flush_step is None or step - self._last_flush_step >= self.flush_every
        ):
            self.stream.flush()
            self._last_flush_step = int(step)
        self.stream.set_time("step", sequence=int(step))
        self.stream.set_time("sim_time", duration=float(stamp))

    def log_observation(self, obs: Observation) -> None:
        rr = self._rr
        self.stream.log("world/robot/camera/rgb", rr.Image(obs.rgb))
        self.stream.log("world/robot/camera/depth", rr.DepthImage(obs.depth, meter=1.0))
        self.stream.log("metrics/odom_v", rr.Scalars([obs.odom_v]))
        self.stream.log("metrics/odom_omega", rr.Scalars([obs.odom_omega]))

    def log_segmentation(self, instances: np.ndarray, instance_categories: Mapping[int, str]) -> None:
        """Instance ids (-1 = nothing) -> category class ids with the recording's annotation context."""
        self.set_categories(sorted(set(instance_categories.values())))
        n = max(instance_categories, default=-1) + 2
        lut = np.zeros(n, dtype=np.uint16)
        for inst, cat in instance_categories.items():
            lut[inst + 1] = self._categories[cat]
        inst = np.clip(np.asarray(instances, dtype=np.int64), -1, n - 2)
        self.stream.log("world/robot/camera/segmentation", self._rr.SegmentationImage(lut[inst + 1]))

    def log_ground_truth(self, gt: GroundTruth, base_pose_3d: np.ndarray | None = None) -> None:
        rr = self._rr
        if base_pose_3d is not None:
            T = np.asarray(base_pose_3d, dtype=np.float64)
            self.stream.log("world/robot", rr.Transform3D(translation=T[:3, 3], mat3x3=T[:3, :3]))
            point = T[:3, 3].tolist()
        else:
            self.stream.log(
                "world/robot",
                rr.Transform3D(translation=[gt.pose.x, gt.pose.y, 0.0], quaternion=_yaw_quat(gt.pose.yaw)),
            )
            point = [gt.pose.x, gt.pose.y, 0.0]
        self._append_traj("ground_truth", [point[0], point[1], 0.02], (30, 120, 230))
        self.log_segmentation(gt.segmentation, gt.instance_categories)
        self.stream.log("metrics/collisions", rr.Scalars([gt.collisions]))

    def log_odometry(self, odom_in_map: Pose2D) -> None:
        """Odometry pose, already mapped into the map frame (e.g. through the ground-truth pose at reset)."""
        rr = self._rr
        self.stream.log(
            "world/odometry",
            rr.Transform3D(
                translation=[odom_in_map.x, odom_in_map.y, 0.0], quaternion=_yaw_quat(odom_in_map.yaw)
            ),
        )
        self._append_traj("odometry", [odom_in_map.x, odom_in_map.y, 0.02], (230, 150, 30))

    def log_estimate(self, estimate_in_map: Pose2D) -> None:
        """The agent's own pose estimate (e.g. scan-matched odometry), mapped into the map frame."""
        rr = self._rr
        self.stream.log(
            "world/estimate",
            rr.Transform3D(
                translation=[estimate_in_map.x, estimate_in_map.y, 0.0],
                quaternion=_yaw_quat(estimate_in_map.yaw),
            ),
        )
        self._append_traj("estimate", [estimate_in_map.x, estimate_in_map.y, 0.02], (40, 190, 90))

    def _append_traj(self, name: str, point: list[float], color: tuple[int, int, int]) -> None:
        self._traj[name].append(point)
        self.stream.log(
            f"world/trajectory/{name}",
            self._rr.LineStrips3D([_decimate(self._traj[name])], colors=[color], radii=0.01),
        )

    def log_profile(self, profile: VelocityProfile, t0: float) -> None:
        """Commanded vs limited v, omega (and wheel targets) at the profile's sample times after `t0` [s]."""
        if profile.n == 0:
            return
        rr = self._rr
        times = t0 + profile.dt * np.arange(1, profile.n + 1)
        index = [rr.TimeColumn("sim_time", duration=times)]
        series = {
            "control/v/limited": profile.v,
            "control/omega/limited": profile.omega,
            "control/v/commanded": np.full(profile.n, profile.commanded_v),
            "control/omega/commanded": np.full(profile.n, profile.commanded_omega),
            "control/wheels/left": profile.wheel_left,
            "control/wheels/right": profile.wheel_right,
        }
        for path, values in series.items():
            self.stream.send_columns(
                path, indexes=index, columns=rr.Scalars.columns(scalars=np.asarray(values, float))
            )

    def log_step(
        self,
        step: int,
        obs: Observation,
        *,
        gt: GroundTruth | None = None,
        base_pose_3d: np.ndarray | None = None,
        odom_in_map: Pose2D | None = None,
        profile: VelocityProfile | None = None,
        profile_t0: float | None = None,
    ) -> None:
        """Everything of one decision step in one call: `profile` (the command sent during the step that ended
        at `obs.stamp`, starting at `profile_t0` [s]), the observation, ground truth and odometry if given."""
        if profile is not None:
            self.log_profile(profile, obs.stamp - profile.duration if profile_t0 is None else profile_t0)
        self.set_time(step, obs.stamp)
        self.log_observation(obs)
        if gt is not None:
            self.log_ground_truth(gt, base_pose_3d)
        if odom_in_map is not None:
            self.log_odometry(odom_in_map)

    def log(self, entity_path: str, archetype: Any, static: bool = False) -> None:
        """Log any Rerun archetype (maps, candidate paths, value maps...) at the current time."""
        self.stream.log(entity_path, archetype, static=static)

    def log_scalar(self, path: str, value: float) -> None:
        self.stream.log(path, self._rr.Scalars([float(value)]))

    def log_event(self, text: str, level: str = "INFO") -> None:
        self.stream.log("events", self._rr.TextLog(text, level=level))

    # ------------------------------------------------------------------ lifecycle
    def flush(self) -> None:
        self.stream.flush()

    def close(self) -> None:
        if not self._closed:
            self._closed = True
            self.stream.flush()
            self.stream.disconnect()

    def __enter__(self) -> RunRecorder:
        return self

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        if exc is not None and not self._closed:
            self.log_event(f"run aborted: {type(exc).__name__}: {exc}", level="ERROR")
        self.close()
