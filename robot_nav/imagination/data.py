"""Chunked on-disk trajectory format for world-model training, and a streaming window dataset.

Layout of a data directory (written by `ShardWriter`, read by `WindowDataset`)::

    DIR/manifest.json        counts, resolution, camera, action statistics, per-shard trajectory lengths
    DIR/shard_00000.npz      one shard: whole trajectories, concatenated along the frame axis T

Arrays of a shard (loaded with `np.load(..., allow_pickle=False)`; no pickle anywhere):

    rgb         (T, R, R, 3) uint8
    depth       (T, R, R)    float16 [m] metric z-depth (0 = no return)
    poses       (T, 3)       float32 (x [m], y [m], yaw [rad]) of base_link in the map frame (ground truth)
    actions     (T, 4)       float32 (dx [m], dy [m], dtheta [rad], kappa [-]); row i = motion from frame i
                             to i+1 in frame i's body frame; each trajectory's last row is 0 (no next frame)
    commanded   (T, 4)       float32 the action the collector asked for (before limiting), same convention
    traj_start  (N + 1,)     int64 offsets of the N trajectories (traj i: frames start[i]..start[i+1]-1)
    traj_text   (N,)         unicode instruction text
    traj_embed  (N, 384)     float16 L2-normalised sentence embedding of the instruction
    traj_scene  (N,)         unicode scene name

A training *window* is m context frames followed by H future frames of one trajectory, plus the H actions
that lead from frame m-1 to m, ..., m+H-2 to m+H-1. Run `python -m robot_nav.imagination.data DIR` to
print a manifest summary.
"""

from __future__ import annotations

import json
import math
import sys
import time
from collections.abc import Iterator
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np
import torch
from torch.utils.data import IterableDataset

from robot_nav.errors import ConfigError, RobotNavError

MANIFEST_NAME = "manifest.json"
FORMAT_VERSION = 1
TEXT_DIM = 384  # all-MiniLM-L6-v2 sentence embedding size


class DataFormatError(RobotNavError):
    """A data directory, manifest or shard is missing or malformed; the message names what is wrong."""


@dataclass(frozen=True)
class CameraInfo:
    """Pinhole camera of the stored frames (optical frame x right, y down, z forward)."""

    width: int  # [px]
    height: int  # [px]
    fx: float  # [px]
    fy: float  # [px]
    cx: float  # [px]
    cy: float  # [px]
    near: float = 0.05  # [m]
    far: float = 10.0  # [m]
    T_base_camera: tuple[float, ...] = tuple(np.eye(4).ravel().tolist())  # 4x4 row-major, camera in base_link

    def matrix(self) -> np.ndarray:
        return np.array([[self.fx, 0, self.cx], [0, self.fy, self.cy], [0, 0, 1]], dtype=np.float64)

    def base_T_cam(self) -> np.ndarray:
        return np.asarray(self.T_base_camera, dtype=np.float64).reshape(4, 4)

    @classmethod
    def from_hfov(cls, size: int, hfov_deg: float = 79.0, cam_height: float = 0.3, far: float = 10.0):
        """A square camera looking along base x at `cam_height` [m] (optical: z fwd, x right, y down)."""
        fx = (size / 2.0) / math.tan(math.radians(hfov_deg) / 2.0)
        T = np.array([[0, 0, 1, 0], [-1, 0, 0, 0], [0, -1, 0, cam_height], [0, 0, 0, 1]], dtype=np.float64)
        return cls(
            size, size, fx, fx, (size - 1) / 2.0, (size - 1) / 2.0, 0.05, far, tuple(T.ravel().tolist())
        )


@dataclass(frozen=True)
class Trajectory:
    """One contiguous trajectory at the model's resolution R (T >= 1 frames)."""

    rgb: np.ndarray  # (T, R, R, 3) uint8
    depth: np.ndarray  # (T, R, R) float [m]
    poses: np.ndarray  # (T, 3) (x, y, yaw) in the map frame
    actions: np.ndarray  # (T - 1, 4) executed (dx, dy, dtheta, kappa) between consecutive frames
    instruction: str
    instruction_embedding: np.ndarray  # (384,) float
    scene: str
    commanded: np.ndarray | None = None  # (T - 1, 4) requested actions; None -> same as actions

    def __post_init__(self) -> None:
        T = self.rgb.shape[0]
        if self.rgb.ndim != 4 or self.rgb.shape[-1] != 3 or self.rgb.dtype != np.uint8:
            raise DataFormatError(
                f"Trajectory.rgb must be (T, R, R, 3) uint8, got {self.rgb.shape} {self.rgb.dtype}"
            )
        if self.depth.shape != self.rgb.shape[:3]:
            raise DataFormatError(f"Trajectory.depth must be {self.rgb.shape[:3]}, got {self.depth.shape}")
        if self.poses.shape != (T, 3):
            raise DataFormatError(f"Trajectory.poses must be ({T}, 3), got {self.poses.shape}")
        if self.actions.shape != (max(T - 1, 0), 4):
            raise DataFormatError(f"Trajectory.actions must be ({T - 1}, 4), got {self.actions.shape}")
        if self.commanded is not None and self.commanded.shape != self.actions.shape:
            raise DataFormatError(
                f"Trajectory.commanded must be {self.actions.shape}, got {self.commanded.shape}"
            )
        if self.instruction_embedding.shape != (TEXT_DIM,):
            raise DataFormatError(
                f"instruction_embedding must be ({TEXT_DIM},), got {self.instruction_embedding.shape}"
            )
        for name in ("depth", "poses", "actions"):
            if not np.all(np.isfinite(getattr(self, name))):
                raise DataFormatError(f"Trajectory.{name} contains non-finite values")


@dataclass(frozen=True)
class ActionStats:
    """Per-component statistics of the executed actions of a split (for conditioning normalisation)."""

    mean: tuple[float, float, float, float]  # (dx [m], dy [m], dtheta [rad], kappa [-])
    std: tuple[float, float, float, float]
    abs_mean: tuple[float, float, float, float]
    count: int  # number of actions

    @property
    def scales(self) -> tuple[float, float, float]:
        """(sx, sy, sk): the scales used by the action tokens; floored so an unused axis stays finite."""
        sx = max(float(np.hypot(self.mean[0], self.std[0])), 1e-3)
        sy = max(float(np.hypot(self.mean[1], self.std[1])), 1e-3)
        sk = max(float(np.hypot(self.mean[3], self.std[3])), 1e-3)
        return sx, sy, sk

    @classmethod
    def default(cls) -> ActionStats:
        """Stats of a 0.25 m/s robot at control_dt = 0.1 s (used only when no manifest is available)."""
        return cls((0.02, 0.0, 0.0, 1.0), (0.01, 0.002, 0.05, 0.2), (0.02, 0.001, 0.04, 1.0), 0)


@dataclass(frozen=True)
class ShardInfo:
    file: str
    frames: int
    traj_lengths: tuple[int, ...]

    def windows(self, length: int) -> int:
        """Windows spanning `length` stored frames (a strided window of L frames spans (L - 1) * s + 1)."""
        return sum(max(n - length + 1, 0) for n in self.traj_lengths)


@dataclass(frozen=True)
class Manifest:
    version: int
    resolution: int  # [px] square frames R x R
    split: str
    frames: int
    trajectories: int
    shards: tuple[ShardInfo, ...]
    action_stats: ActionStats
    camera: CameraInfo
    scenes: tuple[str, ...]
    control_dt: float = 0.1  # [s]
    write_seconds: float = 0.0  # [s] wall time spent inside the writer (compress + write)
    bytes: int = 0  # total shard bytes on disk

    def windows(self, length: int) -> int:
        return sum(s.windows(length) for s in self.shards)

    def to_json(self) -> str:
        return json.dumps(asdict(self), indent=1)

    @classmethod
    def from_json(cls, text: str) -> Manifest:
        d = json.loads(text)
        try:
            return cls(
                version=int(d["version"]),
                resolution=int(d["resolution"]),
                split=str(d["split"]),
                frames=int(d["frames"]),
                trajectories=int(d["trajectories"]),
                shards=tuple(
                    ShardInfo(s["file"], int(s["frames"]), tuple(s["traj_lengths"])) for s in d["shards"]
                ),
                action_stats=ActionStats(
                    **{k: (tuple(v) if isinstance(v, list) else v) for k, v in d["action_stats"].items()}
                ),
                camera=CameraInfo(
                    **{k: (tuple(v) if isinstance(v, list) else v) for k, v in d["camera"].items()}
                ),
                scenes=tuple(d["scenes"]),
                control_dt=float(d.get("control_dt", 0.1)),
                write_seconds=float(d.get("write_seconds", 0.0)),
                bytes=int(d.get("bytes", 0)),
            )
        except (KeyError, TypeError) as exc:
            raise DataFormatError(f"manifest is missing or has a malformed field: {exc}") from exc


def load_manifest(data_dir: str | Path) -> Manifest:
    path = Path(data_dir) / MANIFEST_NAME
    if not path.is_file():
        raise DataFormatError(f"no {MANIFEST_NAME} in {data_dir} (write data with `robot-nav collect`)")
    try:
        man = Manifest.from_json(path.read_text())
    except json.JSONDecodeError as exc:
        raise DataFormatError(f"{path} is not valid JSON: {exc}") from exc
    if man.version != FORMAT_VERSION:
        raise DataFormatError(f"{path}: format version {man.version}, this code reads {FORMAT_VERSION}")
    return man


class ShardWriter:
    """Append trajectories; flushes a shard when it holds >= `frames_per_shard` frames; `close()` writes the
    manifest. Trajectories longer than a shard are split with an overlap of `overlap` frames so that no
    training window is lost at the cut. Usable as a context manager.
    """

    def __init__(
        self,
        out_dir: str | Path,
        resolution: int,
        split: str,
        camera: CameraInfo,
        frames_per_shard: int = 2048,
        control_dt: float = 0.1,
        overlap: int = 7,
        compress: bool = True,
    ) -> None:
        if resolution <= 0 or frames_per_shard <= overlap:
            raise ConfigError(
                f"bad writer config: resolution={resolution}, frames_per_shard={frames_per_shard}"
            )
        self.out_dir = Path(out_dir)
        self.out_dir.mkdir(parents=True, exist_ok=True)
        if (self.out_dir / MANIFEST_NAME).exists():
            raise DataFormatError(
                f"{self.out_dir} already holds a data set ({MANIFEST_NAME}); choose a new --out"
            )
        self.resolution, self.split, self.camera = resolution, split, camera
        self.frames_per_shard, self.control_dt, self.overlap, self.compress = (
            frames_per_shard,
            control_dt,
            overlap,
            compress,
        )
        self._pending: list[Trajectory] = []
        self._pending_frames = 0
        self._shards: list[ShardInfo] = []
        self._scenes: set[str] = set()
        self._n_traj = 0
        self._sum = np.zeros(4)
        self._sumsq = np.zeros(4)
        self._abs = np.zeros(4)
        self._count = 0
        self._seconds = 0.0
        self._bytes = 0
        self.closed = False

    @property
    def frames(self) -> int:
        return sum(s.frames for s in self._shards) + self._pending_frames

    def append(self, traj: Trajectory) -> None:
        if self.closed:
            raise RobotNavError("ShardWriter is closed")
        if traj.rgb.shape[1:3] != (self.resolution, self.resolution):
            raise DataFormatError(f"frames are {traj.rgb.shape[1:3]}, writer expects {self.resolution}^2")
        T = traj.rgb.shape[0]
        if T > self.frames_per_shard:  # split with overlap so windows across the cut survive
            step = self.frames_per_shard - self.overlap
            for s in range(0, T - self.overlap, step):
                e = min(s + self.frames_per_shard, T)
                self.append(_slice_traj(traj, s, e))
            return
        a = traj.actions.astype(np.float64)
        self._sum += a.sum(0)
        self._sumsq += (a**2).sum(0)
        self._abs += np.abs(a).sum(0)
        self._count += a.shape[0]
        self._pending.append(traj)
        self._pending_frames += T
        self._scenes.add(traj.scene)
        self._n_traj += 1
        if self._pending_frames >= self.frames_per_shard:
            self.flush()

    def flush(self) -> None:
        if not self._pending:
            return
        t0 = time.perf_counter()
        trajs = self._pending
        lengths = [t.rgb.shape[0] for t in trajs]
        start = np.concatenate([[0], np.cumsum(lengths)]).astype(np.int64)

        def pad(a: np.ndarray) -> np.ndarray:
            return np.concatenate([a.astype(np.float32), np.zeros((1, 4), np.float32)], 0)

        arrays = {
            "rgb": np.concatenate([t.rgb for t in trajs], 0),
            "depth": np.concatenate([t.depth for t in trajs], 0).astype(np.float16),
            "poses": np.concatenate([t.poses for t in trajs], 0).astype(np.float32),
            "actions": np.concatenate([pad(t.actions) for t in trajs], 0),
            "commanded": np.concatenate(
                [pad(t.actions if t.commanded is None else t.commanded) for t in trajs], 0
            ),
            "traj_start": start,
            "traj_text": np.array([t.instruction for t in trajs], dtype=np.str_),
            "traj_embed": np.stack([t.instruction_embedding for t in trajs]).astype(np.float16),
            "traj_scene": np.array([t.scene for t in trajs], dtype=np.str_),
        }
        name = f"shard_{len(self._shards):05d}.npz"
        path = self.out_dir / name
        (np.savez_compressed if self.compress else np.savez)(path, **arrays)
        self._bytes += path.stat().st_size
        self._shards.append(ShardInfo(name, int(start[-1]), tuple(lengths)))
        self._pending, self._pending_frames = [], 0
        self._seconds += time.perf_counter() - t0

    def close(self) -> Manifest:
        self.flush()
        n = max(self._count, 1)
        mean = self._sum / n
        std = np.sqrt(np.maximum(self._sumsq / n - mean**2, 0.0))
        stats = ActionStats(
            tuple(float(v) for v in mean),
            tuple(float(v) for v in std),
            tuple(float(v) for v in self._abs / n),
            self._count,
        )
        man = Manifest(
            FORMAT_VERSION,
            self.resolution,
            self.split,
            sum(s.frames for s in self._shards),
            self._n_traj,
            tuple(self._shards),
            stats,
            self.camera,
            tuple(sorted(self._scenes)),
            self.control_dt,
            self._seconds,
            self._bytes,
        )
        (self.out_dir / MANIFEST_NAME).write_text(man.to_json())
        self.closed = True
        return man

    def __enter__(self) -> ShardWriter:
        return self

    def __exit__(self, *exc: object) -> None:
        if not self.closed:
            self.close()


def _slice_traj(t: Trajectory, s: int, e: int) -> Trajectory:
    return Trajectory(
        t.rgb[s:e],
        t.depth[s:e],
        t.poses[s:e],
        t.actions[s : e - 1],
        t.instruction,
        t.instruction_embedding,
        t.scene,
        None if t.commanded is None else t.commanded[s : e - 1],
    )


@dataclass(frozen=True)
class Shard:
    """A loaded shard (see the module docstring for the arrays)."""

    rgb: np.ndarray
    depth: np.ndarray
    poses: np.ndarray
    actions: np.ndarray
    commanded: np.ndarray
    traj_start: np.ndarray
    traj_text: np.ndarray
    traj_embed: np.ndarray
    traj_scene: np.ndarray

    def window_starts(self, length: int) -> np.ndarray:
        """(W, 2) int64 rows (frame index of the window's first frame, trajectory index)."""
        out = []
        for i in range(len(self.traj_start) - 1):
            s, e = int(self.traj_start[i]), int(self.traj_start[i + 1])
            if e - s >= length:
                idx = np.arange(s, e - length + 1)
                out.append(np.stack([idx, np.full_like(idx, i)], 1))
        return np.concatenate(out, 0) if out else np.zeros((0, 2), np.int64)


def load_shard(path: str | Path) -> Shard:
    try:
        with np.load(path, allow_pickle=False) as z:
            return Shard(**{k: z[k] for k in Shard.__dataclass_fields__})
    except FileNotFoundError as exc:
        raise DataFormatError(f"shard {path} is missing") from exc
    except (KeyError, ValueError, OSError, EOFError) as exc:
        raise DataFormatError(f"shard {path} is unreadable or incomplete: {exc}") from exc


@dataclass(frozen=True)
class Window:
    """m + H consecutive frames of one trajectory, as tensors ready for the model."""

    frames: torch.Tensor  # (m + H, 4, R, R) float32: RGB in [-1, 1] and depth channel (see depth_to_channel)
    depth: torch.Tensor  # (m + H, R, R) float32 [m]
    poses: torch.Tensor  # (m + H, 3) float32 map-frame poses
    actions: torch.Tensor  # (H, 4) float32 executed (dx, dy, dtheta, kappa) from frame m-1+i to m+i
    text: torch.Tensor  # (384,) float32 instruction embedding
    latents: torch.Tensor | None = None  # (m + H, C, h, w) cached scaled VAE latents (with a latent cache)


@dataclass(frozen=True)
class WindowBatch:
    frames: torch.Tensor  # (B, m + H, 4, R, R)
    depth: torch.Tensor  # (B, m + H, R, R)
    poses: torch.Tensor  # (B, m + H, 3)
    actions: torch.Tensor  # (B, H, 4)
    text: torch.Tensor  # (B, 384)
    latents: torch.Tensor | None = None  # (B, m + H, C, h, w)


def collate_windows(ws: list[Window]) -> WindowBatch:
    def stack(f: str) -> torch.Tensor | None:
        vals = [getattr(w, f) for w in ws]
        return None if any(v is None for v in vals) else torch.stack(vals)

    return WindowBatch(*(stack(f) for f in Window.__dataclass_fields__))


DEPTH_MAX = 6.0  # [m] depth mapped to the channel value +1 (indoor scenes; farther is clipped)


def depth_to_channel(depth: torch.Tensor, depth_max: float = DEPTH_MAX) -> torch.Tensor:
    """Metric depth [m] -> model channel in [-1, 1] (linear, clipped at depth_max)."""
    return (depth / depth_max).clamp(0.0, 1.0) * 2.0 - 1.0


def channel_to_depth(ch: torch.Tensor, depth_max: float = DEPTH_MAX) -> torch.Tensor:
    return ((ch.clamp(-1.0, 1.0) + 1.0) * 0.5) * depth_max


def frames_to_tensor(rgb: np.ndarray, depth: np.ndarray) -> torch.Tensor:
    """(T, R, R, 3) uint8 + (T, R, R) [m] -> (T, 4, R, R) float32 model input. Non-finite depth (no return)
    becomes 0, as the collector stores it, so one invalid pixel cannot turn the whole latent into NaN."""
    x = torch.from_numpy(np.ascontiguousarray(rgb)).permute(0, 3, 1, 2).float() / 127.5 - 1.0
    depth = np.nan_to_num(np.asarray(depth, np.float32), nan=0.0, posinf=0.0, neginf=0.0)
    d = depth_to_channel(torch.from_numpy(depth))[:, None]
    return torch.cat([x, d], 1)


def compose_actions(actions: np.ndarray) -> np.ndarray:
    """(s, 4) consecutive body-frame motions (dx, dy, dtheta, kappa) -> (4,) the single motion from the first
    frame to the last (SE(2) composition, each step expressed in the frame reached by the ones before it;
    kappa adds up, so the composed step lasts the sum of the control periods)."""
    x = y = th = k = 0.0
    for dx, dy, dth, kap in np.asarray(actions, np.float64):
        c, s_ = np.cos(th), np.sin(th)
        x, y = x + c * dx - s_ * dy, y + s_ * dx + c * dy
        th, k = th + dth, k + kap
    th = (th + np.pi) % (2 * np.pi) - np.pi
    return np.array([x, y, th, k], np.float64)


def strided_actions(actions: np.ndarray, starts: np.ndarray, stride: int, steps: int) -> np.ndarray:
    """actions (T, 4) of a shard, window first-action indices (W,) -> (W, steps, 4): each model step
    composes `stride` stored steps."""
    out = np.zeros((len(starts), steps, 4), np.float64)
    for w, a0 in enumerate(starts):
        for k in range(steps):
            i = int(a0) + k * stride
            out[w, k] = compose_actions(actions[i : i + stride])
    return out


def strided_action_stats(
    data_dir: str | Path, stride: int, max_windows: int = 20000, seed: int = 0
) -> ActionStats:
    """Action statistics of `stride`-composed steps (the normalisation of a model trained at that stride).
    stride 1 returns the manifest's own statistics. Reads only the small `actions`/`traj_start` arrays."""
    man = load_manifest(data_dir)
    if stride == 1:
        return man.action_stats
    rows = []
    for info in man.shards:
        try:
            with np.load(Path(data_dir) / info.file, allow_pickle=False) as z:
                acts, ts = z["actions"], z["traj_start"]
        except (OSError, KeyError, ValueError) as exc:
            raise DataFormatError(f"shard {info.file} is unreadable: {exc}") from exc
        for i in range(len(ts) - 1):
            s, e = int(ts[i]), int(ts[i + 1])
            for a0 in range(s, e - stride, stride):
                rows.append(compose_actions(acts[a0 : a0 + stride]))
    if not rows:
        raise DataFormatError(f"{data_dir}: no trajectory is longer than the stride {stride}")
    a = np.asarray(rows)
    if len(a) > max_windows:
        a = a[np.random.default_rng(seed).choice(len(a), max_windows, replace=False)]
    return ActionStats(
        tuple(float(v) for v in a.mean(0)),
        tuple(float(v) for v in a.std(0)),
        tuple(float(v) for v in np.abs(a).mean(0)),
        len(a),
    )


@dataclass(frozen=True)
class StreamPosition:
    """Where a `WindowDataset` iteration is: resume exactly by passing it back."""

    epoch: int = 0
    index: int = 0  # windows already yielded in this epoch


class WindowDataset(IterableDataset):
    """Streams windows of `context` + `horizon` frames from a data directory, endlessly (epoch after epoch).

    Order is a deterministic function of (seed, epoch): shard order is permuted per epoch, shards are read
    `shards_in_memory` at a time and their windows permuted together. `position` (a StreamPosition) says
    where to start; skipping is cheap (whole groups are skipped by their window counts from the manifest).
    """

    def __init__(
        self,
        data_dir: str | Path,
        context: int = 4,
        horizon: int = 4,
        seed: int = 0,
        shards_in_memory: int = 2,
        position: StreamPosition = StreamPosition(),
        epochs: int | None = None,
        latent_dir: str | Path | None = None,
        stride: int = 1,
    ) -> None:
        super().__init__()
        if stride < 1:
            raise DataFormatError(f"WindowDataset stride must be >= 1 stored frames, got {stride}")
        self.data_dir = Path(data_dir)
        self.manifest = load_manifest(self.data_dir)
        self.context, self.horizon, self.seed = context, horizon, seed
        self.stride = stride  # [stored frames] between consecutive window frames
        self.length = (context + horizon - 1) * stride + 1  # stored frames one window spans
        self.shards_in_memory = max(1, shards_in_memory)
        self.position = position
        self.epochs = epochs
        if self.manifest.windows(self.length) == 0:
            raise DataFormatError(f"{data_dir}: no trajectory has {self.length} frames (context + horizon)")
        self.yielded = position  # updated while iterating (the position of the next window)
        self.latent_dir = Path(latent_dir) if latent_dir else None  # per-shard (T, C, h, w) float16 .npy

    def _groups(self, epoch: int) -> list[list[int]]:
        order = np.random.default_rng([self.seed, epoch]).permutation(len(self.manifest.shards))
        g = self.shards_in_memory
        return [order[i : i + g].tolist() for i in range(0, len(order), g)]

    def __iter__(self) -> Iterator[Window]:
        epoch, skip = self.position.epoch, self.position.index
        while self.epochs is None or epoch < self.epochs:
            index = 0
            for gi, group in enumerate(self._groups(epoch)):
                n_group = sum(self.manifest.shards[i].windows(self.length) for i in group)
                if index + n_group <= skip:
                    index += n_group
                    continue
                shards = [load_shard(self.data_dir / self.manifest.shards[i].file) for i in group]
                lats = [self._latents(i, shards[k]) for k, i in enumerate(group)]
                starts = [(si, r) for si, sh in enumerate(shards) for r in sh.window_starts(self.length)]
                perm = np.random.default_rng([self.seed, epoch, gi, 7]).permutation(len(starts))
                for p in perm:
                    if index < skip:
                        index += 1
                        continue
                    si, (f0, ti) = starts[p]
                    index += 1
                    self.yielded = StreamPosition(epoch, index)
                    yield self._window(shards[si], int(f0), int(ti), lats[si])
            epoch, skip = epoch + 1, 0
            self.yielded = StreamPosition(epoch, 0)

    def _latents(self, i: int, sh: Shard) -> np.ndarray | None:
        if self.latent_dir is None:
            return None
        path = self.latent_dir / (Path(self.manifest.shards[i].file).stem + ".npy")
        try:
            z = np.load(path, allow_pickle=False)
        except (OSError, ValueError) as exc:
            raise DataFormatError(f"latent cache {path} is missing or unreadable: {exc}") from exc
        if z.shape[0] != sh.rgb.shape[0]:
            raise DataFormatError(f"latent cache {path} has {z.shape[0]} frames, the shard {sh.rgb.shape[0]}")
        return z

    def _window(self, sh: Shard, f0: int, ti: int, lat: np.ndarray | None = None) -> Window:
        f1, s = f0 + self.length, self.stride
        if s == 1:
            acts = sh.actions[f0 + self.context - 1 : f1 - 1]
        else:  # each model step composes `s` stored steps
            a0 = f0 + (self.context - 1) * s
            acts = strided_actions(sh.actions, np.array([a0]), s, self.horizon)[0]
        return Window(
            frames=frames_to_tensor(sh.rgb[f0:f1:s], sh.depth[f0:f1:s]),
            depth=torch.from_numpy(sh.depth[f0:f1:s].astype(np.float32)),
            poses=torch.from_numpy(sh.poses[f0:f1:s].astype(np.float32)),
            actions=torch.from_numpy(np.asarray(acts, np.float32)),
            text=torch.from_numpy(sh.traj_embed[ti].astype(np.float32)),
            latents=None if lat is None else torch.from_numpy(lat[f0:f1:s].astype(np.float32)),
        )


def iterate_batches(ds: WindowDataset, batch_size: int) -> Iterator[WindowBatch]:
    buf: list[Window] = []
    for w in ds:
        buf.append(w)
        if len(buf) == batch_size:
            yield collate_windows(buf)
            buf = []


@dataclass(frozen=True)
class SyntheticConfig:
    """Synthetic moving-scene trajectories (for tests and smoke runs; not a stand-in for sim data)."""

    trajectories: int = 8
    length: int = 24  # frames per trajectory
    resolution: int = 16  # [px]
    seed: int = 0
    shapes: int = field(default=3)  # coloured vertical stripes (walls) per scene

    def __post_init__(self) -> None:
        if self.trajectories < 1 or self.length < 1 or self.resolution < 4:
            raise ConfigError(f"bad SyntheticConfig {self}")


def synthetic_trajectories(cfg: SyntheticConfig) -> list[Trajectory]:
    """A 1-D 'corridor' world rendered by rotation: each image column sees a wall stripe whose colour and
    depth depend on the heading, so turning shifts the image left/right and driving forward scales depth.
    Actions are exactly consistent with poses, so action conditioning is learnable."""
    rng = np.random.default_rng(cfg.seed)
    R = cfg.resolution
    out = []
    for ti in range(cfg.trajectories):
        colors = rng.uniform(0, 255, (cfg.shapes, 3))
        wall_d = rng.uniform(1.5, 4.0, cfg.shapes)
        pose = np.array([0.0, 0.0, rng.uniform(-np.pi, np.pi)])
        poses, acts = [pose.copy()], []
        for _ in range(cfg.length - 1):
            turn = rng.random() < 0.5
            a = np.array(
                [0.0 if turn else rng.uniform(0.01, 0.05), 0.0, rng.uniform(-0.3, 0.3) if turn else 0.0, 1.0]
            )
            c, s = np.cos(pose[2]), np.sin(pose[2])
            pose = pose + np.array([c * a[0] - s * a[1], s * a[0] + c * a[1], a[2]])
            poses.append(pose.copy())
            acts.append(a)
        P = np.array(poses)
        cols = np.linspace(-0.6, 0.6, R)
        ang = P[:, 2:3] + cols[None]  # (T, R) viewing angle per column
        sector = (np.floor((ang % (2 * np.pi)) / (2 * np.pi) * cfg.shapes).astype(int)) % cfg.shapes
        dist = wall_d[sector] - P[:, 0:1] * 0.5  # moving forward brings walls closer
        rows = np.abs(np.linspace(-1, 1, R))[None, :, None]  # (1, R, 1)
        shade = np.clip(1.0 - 0.15 * dist[:, None, :], 0.1, 1.0)  # (T, 1, R)
        wall = rows < (1.0 / np.maximum(dist[:, None, :], 0.5))
        rgb = np.where(wall[..., None], colors[sector][:, None, :, :] * shade[..., None], 60.0)
        depth = np.where(wall, dist[:, None, :], 5.0).astype(np.float32)
        text = f"synthetic corridor {ti}"
        emb = rng.normal(size=TEXT_DIM)
        out.append(
            Trajectory(
                np.clip(rgb, 0, 255).astype(np.uint8),
                depth,
                P.astype(np.float32),
                np.array(acts, np.float32).reshape(-1, 4),
                text,
                (emb / np.linalg.norm(emb)).astype(np.float32),
                f"synthetic_{ti % 2}",
            )
        )
    return out


def write_synthetic(out_dir: str | Path, cfg: SyntheticConfig, frames_per_shard: int = 64) -> Manifest:
    with ShardWriter(
        out_dir, cfg.resolution, "synthetic", CameraInfo.from_hfov(cfg.resolution), frames_per_shard
    ) as w:
        for t in synthetic_trajectories(cfg):
            w.append(t)
    return load_manifest(out_dir)


if __name__ == "__main__":
    m = load_manifest(sys.argv[1])
    print(f"{m.frames} frames, {m.trajectories} trajectories, {len(m.shards)} shards, {m.bytes / 1e6:.1f} MB")
    print(f"action stats: {m.action_stats}")
