"""The imagination score term of the `vista` / `vistav2` agent variants (VISTAv2's re-ranking).

`build_score_term(variant)` builds the variant's shipped term config (`default_term_config`: preset "route"
for vistav2, "near" for vista), loads its world model (`ImaginationTermConfig.weights_path`: the long-stride
`weights/wm_long.pt` when the term imagines along the route, else the 2-step student
`weights/wm_student_2step.pt`; bf16 where the CPU has bf16 hardware, else fp32: `rollout.inference_dtype`;
the "bmm" attention kernel, `ImaginationTermConfig.attention`; the env `ROBOT_NAV_WM_WEIGHTS` or
`ImaginationTermConfig.weights` override the path), the language scorer (per-pixel alignment of imagined
RGB) and, for `vistav2`, the I2V head (`weights/i2v_head.safetensors`; the default head parameters when it
is missing), and returns an `ImaginationTerm` — a `robot_nav.agent.interfaces` `ScoreTerm` (and
`ValueConcentrationSource`).

The dataclass defaults of `ImaginationTermConfig` are the "near" term: per decision, only on the planner's
final beam layer (candidates with n*H actions), the candidates are pre-ranked by S_base + the variant's
V_prior term (the same `PriorTermConfig` the agent uses), the top K (default 8) get one batched world-model
rollout (K candidates x S samples; every `frame_stride` candidate actions composed into one model step), and

- `vista`:   S_img = l1 * sum_tau gamma_img^tau frame_score(imagined RGB_tau)  (mean over samples; no map,
             no traversability, no gating);
- `vistav2`: I2V cues -> Pi per pixel -> splat at c_tau onto the 80x80 / 12 m egocentric grid -> V_img =
             LSE over decoded tau -> S_img = l1 * (sum_tau gamma^tau V_img(x_tau, y_tau) along the poses
             + l_path * gamma^T * mean V_img along the grid path beyond x_end), dropped for candidates
             whose sigma_A is above the theta percentile.

Candidates outside the top K (and gated ones) get 0; with `FusionConfig.center` the scored ones are centred
on their mean, so the term re-ranks and never rewards merely being imagined. The context is the last m
observations spaced `frame_stride` decisions apart (padded with the oldest at the episode start).
`term.last_debug` (`ImaginationDebug`) holds the step's imagined frames, maps, gate and timings; at a decision
between imagined ones (`imagine_every` > 1) `term.last_reuse` (`ReuseDebug`) says which imagined values each
target took.

Options for deciding between targets (docs/imagination_decisions.md), each off in the dataclass defaults;
vistav2's "route" preset sets the first two (the route reading, layer "first") with reach 3 m, every 4th
decision, l1 = 20 and no gate:

- `FusionConfig.reading = "route"`: V_img is read over the cells the imagined frames observe along the
  candidate's route toward its target (observed cells only), not at x_tau, which no imagined frame sees;
- `layer = "first"`: the term acts on the first beam layer, where the beam decides which targets survive:
  the best candidate of every target (up to K) is extended along its path to n*H actions
  (`Planner.extend`) and imagined; the resulting per-target term is added to every candidate of that
  target in every layer of this decision, so it can change which target is pursued;
- `FusionConfig.target_scale = "gap"`: the term's spread is scaled to the pre-score gap between targets;
- `frames = "oracle"`: the true frames the robot would see at each imagined camera pose, rendered by a
  `FrameSource` the harness attaches (simulator only, privileged), fed to the same head, gate, fusion and
  search as the world model's frames: the upper bound of what imagination can do.

    robot-nav run --variant vistav2 --max-steps 20
"""

from __future__ import annotations

import math
import os
import time
from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from types import MappingProxyType

import cv2
import numpy as np
import torch

from robot_nav.agent.interfaces import FrameSource, ScoreContext
from robot_nav.agent.planner import Candidate
from robot_nav.agent.scoring import PriorTermConfig, PriorValueTerm
from robot_nav.agent.stop import ValueConcentration
from robot_nav.errors import CheckpointError, ConfigError, RobotNavError
from robot_nav.imagination.cdit import ATTENTION_KERNELS
from robot_nav.robot.kinematics import relative_poses
from robot_nav.robot.types import Observation, Pose2D
from robot_nav.value.fusion import (
    FusionConfig,
    apply_gate,
    fusion_scores,
    gate,
    lse_aggregate,
    path_points,
    path_scores,
    route_polyline,
    route_scores,
    scale_to_gap,
    value_concentration,
)
from robot_nav.value.head import CueConfig, I2VHead, alignment_cues, default_head_path, dense_cues, load_head
from robot_nav.value.projection import (
    EgoGridConfig,
    FloorView,
    ego_from_map,
    floor_view,
    scale_intrinsics,
    splat,
)

TERM_VARIANTS = ("vista", "vistav2")
SELECTIONS = ("top", "per_target")  # ImaginationTermConfig.selection
FRAME_SOURCES = ("model", "oracle")  # ImaginationTermConfig.frames
LAYERS = ("final", "first")  # ImaginationTermConfig.layer
PRESETS = ("near", "route")  # shipped term configs (default_term_config)
DEFAULT_PRESETS = MappingProxyType({"vista": "near", "vistav2": "route"})  # variant -> its shipped preset
WM_WEIGHTS_ENV = "ROBOT_NAV_WM_WEIGHTS"
HEAD_WEIGHTS_ENV = "ROBOT_NAV_I2V_WEIGHTS"


@dataclass(frozen=True)
class ImaginationTermConfig:
    variant: str = "vistav2"  # "vista" (frame-level scores) or "vistav2" (I2V value map + fusion + gate)
    weights: str | None = None  # world-model checkpoint; None = $ROBOT_NAV_WM_WEIGHTS, else the shipped
    # model for the reach: weights/wm_long.pt when reach > 0, else weights/wm_student_2step.pt (weights_path)
    head_weights: str | None = None  # I2V head; None = $ROBOT_NAV_I2V_WEIGHTS or weights/i2v_head.safetensors
    samples: int = 2  # S [rollouts] per candidate (different noise) for sigma_A and the spreads
    sample_steps: int | None = None  # [denoising steps] of the student sampler; None = the checkpoint's
    # (2 for the shipped 2-step student, 4 for weights/wm_student.pt; docs/value.md "Fewer denoising steps")
    decode_every: int = 2  # [model steps] only every this-th predicted latent is decoded
    resolution: int = 64  # R [px] model frame size (observations are resized to it)
    top_k: int = 8  # K [candidates] of the final beam layer that are imagined
    # which K: "top" = the K best by S_base + V_prior (in practice heading offsets towards one target:
    # 1.04 distinct targets per decision measured, docs/value.md "What the term can change"); "per_target"
    # = round robin over the targets, best candidate of every target first, then every target's second, ...
    selection: str = "top"
    final_actions: int = 8  # [actions] candidates with at least this many actions are the final layer
    first_actions: int = 4  # [actions] candidates with this many actions are the first beam layer (H)
    # where the term acts (LAYERS): "final" = on the final layer's top K (the term before 2026-12-20);
    # "first" = on the first layer, one imagined candidate per target (the best of the K best targets),
    # extended along its path to final_actions; its term is added to all of the target's candidates
    layer: str = "final"
    # imagined frames from (FRAME_SOURCES): "model" = the world model; "oracle" = the true frames rendered
    # at the imagined camera poses by an attached FrameSource (simulator only; privileged upper bound)
    frames: str = "model"
    # [m] with layer "first": imagine along each target's route this far (the candidate continued along its
    # grid path by pure pursuit, stopping at the target facing its frontier), the model's horizon split
    # evenly over it (one model step = the composition of that many actions); 0 = as far as the final beam
    # layer's actions reach (~0.7 m for the shipped planner)
    reach: float = 0.0
    # [decisions] layer "first": the world model runs on every this-th decision only; in between, each
    # target takes the raw value imagined for the nearest target of the last imagined decision within
    # reuse_radius (scaled and gated with the current decision's targets), a target without one gets no
    # term. 1 = imagine at every decision. Frontier targets move little between decisions.
    imagine_every: int = 1
    reuse_radius: float = 0.5  # [m] how far a target may have moved and still take its last imagined value
    bf16: bool | None = None  # bf16 (True) / fp32 (False) world model; None = bf16 only where the CPU
    # has bf16 hardware (AMX / AVX512-BF16; `rollout.inference_dtype`). Sampler arithmetic stays fp32.
    # the world model's attention kernel (ATTENTION_KERNELS): "bmm" = matmul, softmax, matmul in the model
    # dtype (1.08-1.13x less CPU per rollout in bf16; no chosen candidate changed in 229 decisions);
    # "sdpa" = flash, as the model was trained and `eval-wm` runs it (benchmarks/results/world_model_cost/)
    attention: str = "bmm"
    seed: int = 0  # [-] rollout noise seed (reset per episode)
    threads: int = 0  # [threads] torch threads during the rollout; 0 = leave torch's setting (loaded: use 1)
    fusion: FusionConfig = field(default_factory=FusionConfig)
    grid: EgoGridConfig = field(default_factory=EgoGridConfig)
    cues: CueConfig = field(default_factory=CueConfig)

    def __post_init__(self) -> None:
        if self.variant not in TERM_VARIANTS:
            raise ConfigError(
                f"ImaginationTermConfig.variant must be one of {TERM_VARIANTS}, got {self.variant!r}"
            )
        if self.bf16 is not None and not isinstance(self.bf16, bool):
            raise ConfigError(f"ImaginationTermConfig.bf16 must be True, False or None, got {self.bf16!r}")
        if not (isinstance(self.threads, int) and self.threads >= 0):
            raise ConfigError(f"ImaginationTermConfig.threads must be an int >= 0, got {self.threads!r}")
        steps = self.sample_steps
        if steps is not None and (not isinstance(steps, int) or isinstance(steps, bool) or steps < 1):
            raise ConfigError(
                f"ImaginationTermConfig.sample_steps must be None or an int >= 1, got {self.sample_steps!r}"
            )
        if self.attention not in ATTENTION_KERNELS:
            raise ConfigError(
                f"ImaginationTermConfig.attention must be one of {ATTENTION_KERNELS}, got {self.attention!r}"
            )
        if self.frames not in FRAME_SOURCES:
            raise ConfigError(
                f"ImaginationTermConfig.frames must be one of {FRAME_SOURCES}, got {self.frames!r}"
            )
        if self.layer not in LAYERS:
            raise ConfigError(f"ImaginationTermConfig.layer must be one of {LAYERS}, got {self.layer!r}")
        reach = self.reach
        if isinstance(reach, bool) or not isinstance(reach, (int, float)) or not (0.0 <= reach <= 20.0):
            raise ConfigError(
                f"ImaginationTermConfig.reach must be a number of metres in [0, 20], got {reach!r}"
            )
        if reach > 0 and self.layer != "first":
            raise ConfigError(
                f"ImaginationTermConfig.reach {reach!r} needs layer 'first' (it imagines along each "
                "target's route); the final-layer term is preset 'near' (--imagination-preset near)"
            )
        if self.imagine_every != 1 and self.layer != "first":
            raise ConfigError(
                f"ImaginationTermConfig.imagine_every {self.imagine_every!r} needs layer 'first' (it reuses "
                "each target's imagined value); the final-layer term is preset 'near' "
                "(--imagination-preset near)"
            )
        rr = self.reuse_radius
        if isinstance(rr, bool) or not isinstance(rr, (int, float)) or not (0.0 <= rr < math.inf):
            raise ConfigError(
                f"ImaginationTermConfig.reuse_radius must be a finite number of metres >= 0, got {rr!r}"
            )
        names = (
            "samples",
            "decode_every",
            "resolution",
            "top_k",
            "final_actions",
            "first_actions",
            "imagine_every",
        )
        for name in names:
            value = getattr(self, name)
            if not (isinstance(value, int) and value >= 1):
                raise ConfigError(f"ImaginationTermConfig.{name} must be an int >= 1, got {value!r}")
        if self.selection not in SELECTIONS:
            raise ConfigError(
                f"ImaginationTermConfig.selection must be one of {SELECTIONS}, got {self.selection!r}"
            )
        if self.resolution < 8:
            raise ConfigError(f"ImaginationTermConfig.resolution must be >= 8 px, got {self.resolution}")

    def weights_path(self) -> Path:
        """`weights`, else $ROBOT_NAV_WM_WEIGHTS, else the shipped world model for this reach: the
        long-stride `weights/wm_long.pt` along the route (reach > 0), the 2-step student otherwise."""
        from robot_nav.paths import default_wm_weights, route_wm_weights

        shipped = route_wm_weights() if self.reach > 0 else default_wm_weights()
        return Path(self.weights or os.environ.get(WM_WEIGHTS_ENV) or shipped)

    def head_path(self) -> Path:
        return Path(self.head_weights or os.environ.get(HEAD_WEIGHTS_ENV) or default_head_path())


@dataclass(frozen=True, eq=False)
class ImaginationDebug:
    """What the imagination term computed at one decision (for the Rerun recorder and the benchmarks)."""

    step: int  # decision index
    variant: str
    candidates: tuple[Candidate, ...]  # the K imagined candidates (same objects as in the PlanResult)
    decoded_steps: tuple[int, ...]  # model steps tau (1-based) of the decoded frames
    pose_index: tuple[int, ...]  # index into Candidate.poses of c_tau for each decoded step (tau*stride-1;
    #                             with `reach`, the end of model step tau's share of the actions minus 1)
    frame_stride: int  # [decisions] per model step
    rgb: np.ndarray  # (K, H', R, R, 3) uint8 imagined frames (sample 0)
    depth: np.ndarray  # (K, H', R, R) float16 [m] imagined depth (sample 0)
    sigma: np.ndarray  # (K,) sigma_A
    keep: np.ndarray  # (K,) bool: not gated out
    threshold: float  # sigma_A gate threshold (inf: no gate)
    raw: (
        np.ndarray
    )  # (K,) unweighted term: sum_tau gamma^tau V_img(x_tau) (vistav2) / frame-score sum (vista)
    scores: np.ndarray  # (K,) what the term returned for these candidates
    ego: Pose2D  # odom pose of the egocentric grid's origin (the robot at this decision)
    grid: EgoGridConfig
    v_img: np.ndarray | None  # (K, G, G) float16 per-candidate V_img (vistav2)
    observed: np.ndarray | None  # (K, G, G) bool cells some decoded frame saw (vistav2)
    v_img_fused: np.ndarray | None  # (G, G) max of V_img over the kept candidates (vistav2)
    v_prior_ego: np.ndarray | None  # (G, G) V_prior resampled onto the egocentric grid
    fused_map: np.ndarray | None  # (G, G) l1 * V_img_fused + l2 * V_prior_ego
    frame_scores: np.ndarray | None  # (K, H') frame-level alignment of the imagined frames (vista)
    rollout_s: float  # [s] world-model rollout (incl. decoding)
    i2v_s: float  # [s] cues + head + splatting + LSE + fusion (vistav2) / frame scoring (vista)
    total_s: float  # [s] the whole term call
    config: ImaginationTermConfig | None = None  # the resolved term config (logged once per recording)
    head: str = ""  # where the I2V head's parameters came from (fitted file / defaults)
    pre_scores: np.ndarray | None = None  # (K,) S_base + V_prior term of the imagined candidates (pre-rank)
    final_targets: int = 0  # [-] distinct targets among all final-layer candidates the term was given
    target_gap: float = math.nan  # S_base + V_prior of the best candidate of the best target minus that of
    #                               the second-best target (what the term must overcome to change target)
    frames: str = "model"  # FRAME_SOURCES: where the imagined frames came from
    layer: str = "final"  # LAYERS: the beam layer the term imagined at
    reading: str = "poses"  # FusionConfig.reading: where V_img was read
    regions: np.ndarray | None = None  # (K, G, G) bool the cells V_img was read from ("route": the corridor;
    #                                   "poses": the cells of the lookups at x_tau and the path points)
    region_cells: np.ndarray | None = None  # (K,) observed cells of each region ("route": nan raw below min)
    routes_ego: tuple[np.ndarray, ...] = ()  # per candidate what was read along (P, 2) egocentric: its route
    #                                   ("route") / its poses then its path points ("poses")
    floor: FloorView | None = None  # the camera's floor geometry (blind zone, range) at the model resolution
    target_scores: dict[tuple[float, float], float] = field(default_factory=dict)  # target -> term added to
    #                               each of its candidates ("first" layer; empty for "final")


@dataclass(frozen=True, eq=False)
class ReuseDebug:
    """A decision between imagined ones (`imagine_every` > 1): what each of its K best targets took from the
    last imagined decision (for the Rerun recorder and the run's imagination stats)."""

    step: int  # decision index
    source_step: int  # decision whose imagined values were reused
    candidates: tuple[Candidate, ...]  # the best candidate of each of the K best targets (pre-rank)
    pre_scores: np.ndarray  # (K,) S_base + V_prior term of those candidates
    source_distance: np.ndarray  # (K,) [m] to the nearest imagined target of source_step (inf: none)
    raw: np.ndarray  # (K,) the reused raw value (0 where none was within reuse_radius or it was unscored)
    scored: np.ndarray  # (K,) bool: a value was reused
    scores: np.ndarray  # (K,) what the term added to each target's candidates
    target_gap: float  # as ImaginationDebug.target_gap, at this decision
    reuse_radius: float  # [m] ImaginationTermConfig.reuse_radius


class ImaginationTerm:
    """ScoreTerm of `vista` / `vistav2` (see the module docstring)."""

    name = "imagination"

    def __init__(
        self,
        config: ImaginationTermConfig,
        world_model: object,
        scorer: object,
        text_encoder: object,
        prior: PriorTermConfig | None = None,
        head: I2VHead | None = None,
    ) -> None:
        self.config = config
        self.wm = world_model  # robot_nav.imagination.rollout.WorldModel
        self.scorer = scorer  # robot_nav.language.vision.LanguageScorer
        self.text_encoder = text_encoder  # robot_nav.language.text.TextEncoder
        self.prior_term = PriorValueTerm(prior) if prior is not None else None
        self.head = head or I2VHead()
        cdit_cfg = self.wm.cdit.config  # type: ignore[attr-defined]
        self.m = int(cdit_cfg.context_frames)
        self.stride = int(getattr(cdit_cfg, "frame_stride", 1))
        self.model_horizon = int(cdit_cfg.horizon)
        if config.reach <= 0 and self.stride > config.final_actions:
            raise ConfigError(
                f"the world model's frame stride ({self.stride} actions per model step) is longer than the "
                f"candidates it would imagine ({config.final_actions} actions): imagine along the route "
                "(--imagination-layer first --imagination-reach M, M > 0)"
            )
        self.last_debug: ImaginationDebug | None = None
        self.last_reuse: ReuseDebug | None = None  # the last decision that reused imagined values
        self.frame_source: FrameSource | None = None  # frames = "oracle": attached by the harness
        self.reset("")

    def with_world_model(self, world_model: object) -> ImaginationTerm:
        """A term of the same config, scorer, text encoder, prior and head (fresh episode state) whose
        world-model calls (`encode_frames`, `rollout`, `cdit`) go to `world_model` (e.g. a runner that
        batches the rollouts of several episodes: `robot_nav.harness.lockstep`)."""
        prior = self.prior_term.config if self.prior_term is not None else None
        return ImaginationTerm(self.config, world_model, self.scorer, self.text_encoder, prior, self.head)

    def set_frame_source(self, source: FrameSource | None) -> None:
        """Attach (or detach, None) the renderer of true future frames that `frames = "oracle"` needs."""
        if source is not None and not isinstance(source, FrameSource):
            raise ConfigError(
                f"a frame source needs name and render(poses, ego), got {type(source).__name__}"
            )
        self.frame_source = source

    # ------------------------------------------------------------------------------------------ state
    def reset(self, instruction: str) -> None:
        self.instruction = instruction
        self._history: deque[torch.Tensor] = deque(maxlen=(self.m - 1) * self.stride + 1)
        # VAE latents of the history frames (None until a context needs them), aligned with _history:
        # each observation is encoded once, not once per decision whose context contains it
        self._latents: deque[torch.Tensor | None] = deque(maxlen=self._history.maxlen)
        self._last_stamp: tuple[int, float] | None = None
        self._text = torch.from_numpy(
            np.asarray(self.text_encoder.encode_one(instruction or ""), dtype=np.float32)  # type: ignore[attr-defined]
        )  # (384,)
        self._gen = torch.Generator().manual_seed(self.config.seed)
        self.last_debug = None
        self.last_reuse = None
        # layer = "first": (decision step, target -> term) of the layer the term acted on, for later layers
        self._target_terms: tuple[int, dict[tuple[float, float], float]] = (-1, {})
        # imagine_every > 1: (decision step, targets (K, 2), raw values (K,), scored (K,)) last imagined
        self._imagined: tuple[int, np.ndarray, np.ndarray, np.ndarray] | None = None
        self.reused_decisions = 0  # [decisions] of this episode that reused imagined values

    def _observe(self, obs: Observation) -> None:
        key = (id(obs), float(obs.stamp))
        if self._last_stamp == key:
            return
        self._last_stamp = key
        from robot_nav.imagination.data import frames_to_tensor

        R = self.config.resolution
        rgb = cv2.resize(obs.rgb, (R, R), interpolation=cv2.INTER_AREA)
        depth = cv2.resize(obs.depth.astype(np.float32), (R, R), interpolation=cv2.INTER_NEAREST)
        self._history.append(frames_to_tensor(rgb[None], depth[None])[0])  # (4, R, R)
        self._latents.append(None)

    def _context_index(self) -> list[int]:
        n = len(self._history)
        return [max(n - 1 - i * self.stride, 0) for i in range(self.m - 1, -1, -1)]

    def context_frames(self) -> torch.Tensor:
        """(m, 4, R, R): the last m observations, `frame_stride` decisions apart, oldest first (padded)."""
        hist = list(self._history)
        return torch.stack([hist[i] for i in self._context_index()])

    def context_latents(self) -> torch.Tensor:
        """(m, C, h, w): the VAE latents of `context_frames()`; frames not encoded yet are encoded in one
        batch and cached (with frame_stride 2 that is one new frame per decision instead of m)."""
        idx = self._context_index()
        missing = sorted({i for i in idx if self._latents[i] is None})
        if missing:
            z = self.wm.encode_frames(torch.stack([self._history[i] for i in missing]))  # type: ignore[attr-defined]
            for i, zi in zip(missing, z, strict=True):
                self._latents[i] = zi
        return torch.stack([self._latents[i] for i in idx])  # type: ignore[misc]

    def step_ends(self, n_actions: int) -> list[int]:
        """End (exclusive action index) of each model step over candidates of `n_actions` actions: every
        `frame_stride` actions up to the model's horizon, or with `reach` the horizon split evenly over all
        of them (the candidate was continued as far as the reach)."""
        if self.config.reach > 0:
            steps = min(self.model_horizon, n_actions)
            return [round((t + 1) * n_actions / steps) for t in range(steps)]
        steps = min(self.model_horizon, n_actions // self.stride)
        return [(t + 1) * self.stride for t in range(steps)]

    def candidate_step_ends(self, candidates: Sequence[Candidate]) -> list[int]:
        """`step_ends` of the shortest of `candidates` (the model steps all of them are imagined over)."""
        return self.step_ends(min(len(c.actions) for c in candidates))

    def model_actions(
        self, candidates: Sequence[Candidate], ends: Sequence[int] | None = None
    ) -> tuple[torch.Tensor, int]:
        """(K, H_m, 4) model-step actions (each model step's share of the candidate actions composed), H_m.
        `ends`: a precomputed `candidate_step_ends(candidates)`."""
        from robot_nav.imagination.data import compose_actions

        if ends is None:
            ends = self.candidate_step_ends(candidates)
        out = np.zeros((len(candidates), len(ends), 4))
        for k, c in enumerate(candidates):
            acts = np.array([[a.dx, a.dy, a.dtheta, a.kappa] for a in c.actions], dtype=np.float64)
            for t, end in enumerate(ends):
                out[k, t] = compose_actions(acts[(ends[t - 1] if t else 0) : end])
        return torch.from_numpy(out).float(), len(ends)

    def pose_indices(
        self, candidates: Sequence[Candidate], taus: Sequence[int], ends: Sequence[int] | None = None
    ) -> list[int]:
        """Index into Candidate.poses of the camera pose c_tau of each model step tau (1-based); `ends`: a
        precomputed `candidate_step_ends(candidates)`."""
        if ends is None:
            ends = self.candidate_step_ends(candidates)
        n_poses = min(len(c.poses) for c in candidates)
        return [min(ends[int(t) - 1], n_poses) - 1 for t in taus]

    def reach_actions(self, planner: object) -> int:
        """[actions] how many of the planner's actions travel `reach` metres at its v_max."""
        step = float(planner.limits.v_max) * float(planner.config.kappa) * float(planner.limits.control_dt)  # type: ignore[attr-defined]
        return max(self.config.final_actions, math.ceil(self.config.reach / max(step, 1e-3)))

    # ------------------------------------------------------------------------------------------ score
    def score(self, candidates: Sequence[Candidate], context: ScoreContext) -> np.ndarray:
        t0 = time.perf_counter()
        cfg = self.config
        self._observe(context.observation)
        out = np.zeros(len(candidates))
        if not candidates:
            return out
        n_actions = min(len(c.actions) for c in candidates)
        if cfg.layer == "first":
            if n_actions != cfg.first_actions:  # a later layer: the per-target terms of this decision
                step, terms = self._target_terms
                if step == context.step:
                    out[:] = [terms.get(c.target, 0.0) for c in candidates]
                return out
        elif n_actions < max(cfg.final_actions, self.stride):
            return out  # an earlier beam layer: the world model runs on the final layer only
        pre = np.array([c.S_base for c in candidates], dtype=np.float64)
        if self.prior_term is not None:
            pre = pre + self.prior_term.score(candidates, context)
        targets = [c.target for c in candidates]
        if cfg.layer == "first":  # the best candidate of each of the K best targets
            top = select_candidates(pre, targets, min(cfg.top_k, len(set(targets))), "per_target")
        else:
            top = select_candidates(pre, targets, cfg.top_k, cfg.selection)
        best_per_target: dict[tuple[float, float], float] = {}
        for c, p in zip(candidates, pre, strict=True):
            best_per_target[c.target] = max(p, best_per_target.get(c.target, -math.inf))
        ranked = sorted(best_per_target.values(), reverse=True)
        target_gap = ranked[0] - ranked[1] if len(ranked) > 1 else math.nan
        chosen = [candidates[i] for i in top]
        if (
            cfg.layer == "first"
            and self._imagined is not None
            and context.step - self._imagined[0] < cfg.imagine_every
        ):
            return self._reuse(chosen, pre[top], targets, target_gap, context.step)
        if cfg.layer == "first" and context.planner is not None:  # imagine as far as the final layer reaches
            n = cfg.final_actions if cfg.reach <= 0 else self.reach_actions(context.planner)
            chosen = [context.planner.extend(c, n - len(c.actions)) for c in chosen]
        ends = self.candidate_step_ends(chosen)  # once per decision: rollout, poses c_tau, recording
        actions, steps = self.model_actions(chosen, ends)
        if steps < 1:
            return out
        t_roll = time.perf_counter()
        if cfg.frames == "oracle":
            res = self._oracle_rollout(chosen, steps, context, ends)
        else:
            res = self._model_rollout(actions)
        t_i2v = time.perf_counter()
        taus = np.asarray(res.decoded_steps, dtype=np.int64)
        rgb = res.rgb.float()  # (K, S, H', 3, R, R)
        depth = res.depth.float()  # (K, S, H', R, R)
        K, S, Hd = rgb.shape[:3]
        sigma = res.sigma.float().numpy().astype(np.float64)
        ego = context.observation.odom
        v_prior_ego = None
        if context.v_prior is not None:
            v_prior_ego = ego_from_map(context.v_prior, context.map_state, ego, cfg.grid)
        v_img = observed = v_fused = fused_map = frame_sc = None
        regions = cells = None
        routes: tuple[np.ndarray, ...] = ()
        if cfg.variant == "vista":
            flat = rgb.flatten(0, 2)  # (K*S*H', 3, R, R)
            fs = np.asarray(self.scorer.frame_scores(flat, self.instruction), dtype=np.float64)  # type: ignore[attr-defined]
            frame_sc = fs.reshape(K, S, Hd).mean(axis=1)  # (K, H')
            raw = frame_sc @ (cfg.fusion.gamma_img ** taus.astype(np.float64))  # (K,)
            keep, thr = np.ones(K, dtype=bool), math.inf
        else:
            v_img, observed, raw, regions, cells, routes = self._value_maps(
                chosen, rgb, depth, res, taus, context, ends
            )
            keep, thr = gate(sigma, cfg.fusion.theta)
            kept = np.where(observed & keep[:, None, None], v_img, 0.0)
            v_fused = kept.max(axis=0).astype(np.float32) if K else None
        scored = keep & np.isfinite(raw)  # "route": a region with too few observed cells carries no term
        raw_f = np.where(np.isfinite(raw), raw, 0.0)
        if cfg.fusion.target_scale == "gap":
            fu = cfg.fusion
            scores = scale_to_gap(raw_f, scored, fu.l1, fu.center, target_gap, fu.spread_floor)
        else:
            scores = apply_gate(raw_f, scored, cfg.fusion.l1, cfg.fusion.center)
        target_terms: dict[tuple[float, float], float] = {}
        if cfg.layer == "first":  # every candidate of an imagined target gets its target's term
            for c, sc in zip(chosen, scores, strict=True):
                target_terms[c.target] = float(sc)
            out[:] = [target_terms.get(t, 0.0) for t in targets]
            self._target_terms = (context.step, target_terms)
            if cfg.imagine_every > 1:
                xy = np.array([c.target for c in chosen], dtype=np.float64).reshape(-1, 2)
                self._imagined = (context.step, xy, raw_f.copy(), scored.copy())
        else:
            out[top] = scores
        if v_fused is not None:
            l2 = self.prior_term.config.l2 if self.prior_term is not None else 0.0
            fused_map = cfg.fusion.l1 * v_fused + (l2 * v_prior_ego if v_prior_ego is not None else 0.0)
        t_end = time.perf_counter()
        R = rgb.shape[-1]
        obs = context.observation
        self.last_debug = ImaginationDebug(
            step=context.step,
            variant=cfg.variant,
            candidates=tuple(chosen),
            decoded_steps=tuple(int(t) for t in taus),
            pose_index=tuple(self.pose_indices(chosen, taus, ends)),
            frame_stride=self.stride,
            rgb=(rgb[:, 0].permute(0, 1, 3, 4, 2).clamp(0, 1).numpy() * 255).round().astype(np.uint8),
            depth=depth[:, 0].numpy().astype(np.float16),
            sigma=sigma,
            keep=keep,
            threshold=float(thr),
            raw=np.asarray(raw, dtype=np.float64),
            scores=scores,
            ego=ego,
            grid=cfg.grid,
            v_img=None if v_img is None else v_img.astype(np.float16),
            observed=observed,
            v_img_fused=v_fused,
            v_prior_ego=v_prior_ego,
            fused_map=None if fused_map is None else np.asarray(fused_map, dtype=np.float32),
            frame_scores=frame_sc,
            rollout_s=t_i2v - t_roll,
            i2v_s=t_end - t_i2v,
            total_s=t_end - t0,
            config=cfg,
            head=self.head.source if cfg.variant == "vistav2" else "",
            pre_scores=pre[top],
            final_targets=len(best_per_target),
            target_gap=float(target_gap),
            frames=cfg.frames,
            layer=cfg.layer,
            reading=cfg.fusion.reading,
            regions=regions,
            region_cells=cells,
            routes_ego=routes,
            floor=floor_view(scale_intrinsics(obs.intrinsics, R, R), obs.T_base_camera),
            target_scores=target_terms,
        )
        return out

    @property
    def target_terms(self) -> tuple[int, dict[tuple[float, float], float]]:
        """(decision step, target -> term) of the last decision the term acted on with layer "first"."""
        return self._target_terms[0], dict(self._target_terms[1])

    def _reuse(
        self,
        chosen: Sequence[Candidate],
        pre: np.ndarray,
        targets: Sequence[tuple[float, float]],
        target_gap: float,
        step: int,
    ) -> np.ndarray:
        """A decision between imagined ones (imagine_every > 1): each of `chosen`'s targets (pre-scores
        `pre`) takes the raw value of the nearest target of the last imagined decision within
        reuse_radius, scaled and gated as `score` does with this decision's target gap; per candidate term
        (len(targets),). `last_reuse` records it."""
        cfg = self.config
        assert self._imagined is not None
        source_step, xy, raw0, scored0 = self._imagined
        raw = np.zeros(len(chosen))
        scored = np.zeros(len(chosen), dtype=bool)
        dist = np.full(len(chosen), math.inf)
        for k, c in enumerate(chosen):
            if len(xy):
                d = np.hypot(xy[:, 0] - c.target[0], xy[:, 1] - c.target[1])
                j = int(np.argmin(d))
                dist[k] = d[j]
                if d[j] <= cfg.reuse_radius and scored0[j]:
                    raw[k], scored[k] = raw0[j], True
        fu = cfg.fusion
        if fu.target_scale == "gap":
            scores = scale_to_gap(raw, scored, fu.l1, fu.center, target_gap, fu.spread_floor)
        else:
            scores = apply_gate(raw, scored, fu.l1, fu.center)
        terms = {c.target: float(sc) for c, sc in zip(chosen, scores, strict=True)}
        self._target_terms = (step, terms)
        self.reused_decisions += 1
        self.last_debug = None  # nothing was imagined at this decision
        self.last_reuse = ReuseDebug(
            step=step,
            source_step=source_step,
            candidates=tuple(chosen),
            pre_scores=np.asarray(pre, dtype=np.float64),
            source_distance=dist,
            raw=raw,
            scored=scored,
            scores=np.asarray(scores, dtype=np.float64),
            target_gap=float(target_gap),
            reuse_radius=float(cfg.reuse_radius),
        )
        return np.array([terms.get(t, 0.0) for t in targets])

    def _model_rollout(self, actions: torch.Tensor) -> object:
        """The world model's imagined frames of the candidates' model-step actions (K, H_m, 4)."""
        cfg = self.config
        prev_threads = torch.get_num_threads()
        if cfg.threads:
            torch.set_num_threads(cfg.threads)
        try:
            res = self.wm.rollout(  # type: ignore[attr-defined]
                self.context_latents(),
                actions,
                self._text,
                samples=cfg.samples,
                decode_every=cfg.decode_every,
                generator=self._gen,
            )
        finally:
            if cfg.threads:
                torch.set_num_threads(prev_threads)
        return res

    def _oracle_rollout(
        self,
        chosen: Sequence[Candidate],
        steps: int,
        context: ScoreContext,
        ends: Sequence[int] | None = None,
    ) -> OracleFrames:
        """The true frames at the camera poses the world model would imagine (frames = "oracle"): the same
        decoded model steps and poses c_tau, rendered by the attached FrameSource, resized like the real
        observations (RGB INTER_AREA, depth INTER_NEAREST); one "sample", no spread, sigma_A = 0."""
        cfg = self.config
        if self.frame_source is None:
            raise ConfigError(
                "imagination frames 'oracle' need a frame source: the true future frames are rendered by the "
                "simulator (robot-nav run / eval attach one); no other driver can provide them"
            )
        dec = tuple(range(cfg.decode_every, steps + 1, cfg.decode_every)) or (steps,)
        idx = self.pose_indices(chosen, dec, ends)
        poses = np.array([c.poses[i] for c in chosen for i in idx], dtype=np.float64)
        rgb_n, depth_n = self.frame_source.render(poses, context.observation.odom)
        R = cfg.resolution
        rgb = np.stack([cv2.resize(f, (R, R), interpolation=cv2.INTER_AREA) for f in rgb_n])
        depth = np.stack(
            [cv2.resize(d.astype(np.float32), (R, R), interpolation=cv2.INTER_NEAREST) for d in depth_n]
        )
        K, Hd = len(chosen), len(dec)
        rgb_t = torch.from_numpy(rgb).float().div(255.0).permute(0, 3, 1, 2).reshape(K, 1, Hd, 3, R, R)
        depth_t = torch.from_numpy(depth).float().reshape(K, 1, Hd, R, R)
        zeros = torch.zeros(K, Hd, R, R)
        return OracleFrames(dec, rgb_t, depth_t, torch.zeros(K), zeros, zeros.clone())

    def _value_maps(
        self,
        chosen: Sequence[Candidate],
        rgb: torch.Tensor,
        depth: torch.Tensor,
        res: object,
        taus: np.ndarray,
        context: ScoreContext,
        ends: Sequence[int] | None = None,
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray | None, np.ndarray | None, tuple]:
        """I2V -> splat -> LSE -> fusion: (V_img (K, G, G), observed (K, G, G), raw term (K,), and for the
        "route" reading the regions read (K, G, G), their observed cells (K,) and the routes (egocentric))."""
        cfg = self.config
        K, Hd, R = rgb.shape[0], rgb.shape[2], rgb.shape[-1]
        obs = context.observation
        k_int = scale_intrinsics(obs.intrinsics, R, R)
        rgb_m = rgb.mean(dim=1)  # (K, H', 3, R, R) sample mean
        depth_m = depth.mean(dim=1).numpy()  # (K, H', R, R)
        align = alignment_cues(self.scorer, rgb_m.flatten(0, 1), self.instruction)  # (K*H', 4, R, R)
        cues, valid = dense_cues(
            align,
            depth_m.reshape(K * Hd, R, R),
            k_int,
            obs.T_base_camera,
            res.depth_spread.float().numpy().reshape(K * Hd, R, R),  # type: ignore[attr-defined]
            res.rgb_spread.float().numpy().reshape(K * Hd, R, R),  # type: ignore[attr-defined]
            cfg.cues,
        )
        pi = self.head.confidence(cues)  # (K*H', R, R)
        ego = obs.odom
        idx = self.pose_indices(chosen, taus, ends)
        c_tau = np.array([c.poses[i] for c in chosen for i in idx])
        c_tau_ego = relative_poses(c_tau, ego)  # (K*H', 3)
        proj, seen = splat(
            pi, depth_m.reshape(K * Hd, R, R), c_tau_ego, k_int, obs.T_base_camera, cfg.grid, valid
        )
        G = cfg.grid.cells
        v_img, observed = lse_aggregate(
            proj.reshape(K, Hd, G, G), seen.reshape(K, Hd, G, G), taus, cfg.fusion.beta, cfg.fusion.gamma_img
        )
        fu = cfg.fusion
        if fu.reading == "route":
            routes = tuple(self.route_ego(c, ego) for c in chosen)
            raw, cells, regions = route_scores(
                v_img, observed, list(routes), cfg.grid, fu.corridor, fu.route_gamma, fu.min_cells
            )
            return v_img, observed, raw, regions, cells, routes
        T = min(len(c.poses) for c in chosen)
        poses_ego = relative_poses(np.stack([c.poses[:T] for c in chosen]), ego)  # (K, T, 3)
        raw = fusion_scores(v_img, observed, poses_ego, cfg.grid, cfg.fusion.gamma)
        paths = [np.zeros((0, 2)) for _ in chosen]
        if cfg.fusion.l_path > 0:
            paths = []
            for c in chosen:
                pts = path_points(c.path, c.poses[-1, :2], cfg.fusion.path_lookahead, cfg.grid.resolution)
                pts3 = np.column_stack([pts, np.zeros(len(pts))])
                paths.append(relative_poses(pts3, ego)[:, :2])
            disc_end = cfg.fusion.gamma**T
            raw = raw + cfg.fusion.l_path * disc_end * path_scores(v_img, observed, paths, cfg.grid)
        # what was read (for the recording): the cells of the bilinear lookups at x_tau and the path points
        read = [np.vstack([poses_ego[k, :, :2], paths[k]]) for k in range(K)]
        regions = np.stack([_lookup_cells(pts, cfg.grid) for pts in read])
        return v_img, observed, raw, regions, (regions & observed).sum(axis=(1, 2)), tuple(read)

    def route_ego(self, candidate: Candidate, ego: Pose2D) -> np.ndarray:
        """The candidate's route (P, 2) in the egocentric frame of `ego`: the robot, x_1..x_T, its grid path
        on to the target, `FusionConfig.route_beyond` past it (`value.fusion.route_polyline`)."""
        route = route_polyline(
            np.vstack([[ego.x, ego.y], np.asarray(candidate.poses)[:, :2]]),
            candidate.path,
            None,
            self.config.fusion.route_beyond,
        )
        return relative_poses(np.column_stack([route, np.zeros(len(route))]), ego)[:, :2]

    # ---------------------------------------------------------------------------------- stop cue
    def concentration(self, context: ScoreContext) -> ValueConcentration | None:
        """Share of the fused V_img mass within `concentration_radius` of the robot (vistav2; else None)."""
        self._observe(context.observation)  # every decision (also spin/search) extends the history
        d = self.last_debug
        if d is None or d.step != context.step or d.v_img_fused is None or d.observed is None:
            return None
        seen = (d.observed & d.keep[:, None, None]).any(axis=0)
        mass = value_concentration(d.v_img_fused, seen, d.grid, self.config.fusion.concentration_radius)
        return ValueConcentration(mass_near=mass)


def _lookup_cells(xy: np.ndarray, grid: EgoGridConfig) -> np.ndarray:
    """(G, G) bool: the cells a bilinear lookup (`projection.sample_ego`) at egocentric points xy reads."""
    G, res = grid.cells, grid.resolution
    out = np.zeros((G, G), dtype=bool)
    xy = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
    fx = np.floor((xy[:, 0] + 0.5 * grid.size) / res - 0.5).astype(np.int64)
    fy = np.floor((xy[:, 1] + 0.5 * grid.size) / res - 0.5).astype(np.int64)
    for dx in (0, 1):
        for dy in (0, 1):
            ix, iy = fx + dx, fy + dy
            ok = (ix >= 0) & (ix < G) & (iy >= 0) & (iy < G)
            out[iy[ok], ix[ok]] = True
    return out


@dataclass(frozen=True, eq=False)
class OracleFrames:
    """True frames in the layout of `rollout.RolloutResult` (what the term reads of it), S = 1."""

    decoded_steps: tuple[int, ...]  # model steps tau (1-based) rendered
    rgb: torch.Tensor  # (K, 1, H', 3, R, R) float in [0, 1]
    depth: torch.Tensor  # (K, 1, H', R, R) [m]
    sigma: torch.Tensor  # (K,) zeros: the truth has no spread
    rgb_spread: torch.Tensor  # (K, H', R, R) zeros
    depth_spread: torch.Tensor  # (K, H', R, R) zeros


def select_candidates(
    pre: np.ndarray, targets: Sequence[object], k: int, selection: str = "top"
) -> np.ndarray:
    """Indices of the K candidates to imagine. pre (N,) pre-scores (higher first), targets (N,) hashable.

    "top": the K highest pre-scores. "per_target": rank candidates within their target by pre-score, then
    take rank 0 of every target (best target first), rank 1 of every target, ... until K.
    """
    order = np.argsort(-np.asarray(pre, dtype=np.float64), kind="stable")
    if selection == "top":
        return order[:k]
    if selection != "per_target":
        raise ConfigError(f"selection must be one of {SELECTIONS}, got {selection!r}")
    seen: dict[object, int] = {}
    rank = np.empty(len(order), dtype=np.int64)
    for i in order:
        rank[i] = seen.get(targets[i], 0)
        seen[targets[i]] = rank[i] + 1
    # stable sort of the pre-score order by within-target rank: rank-0s in pre-score order, then rank-1s, ...
    return order[np.argsort(rank[order], kind="stable")][:k]


def default_term_config(variant: str, preset: str | None = None) -> ImaginationTermConfig:
    """The shipped term config of `variant` in `preset` (PRESETS; None = the variant's DEFAULT_PRESETS):
    what `build_score_term(variant)` uses.

    - "near": the term at the planner's final beam layer (~0.7 m of candidate actions) with the short-stride
      2-step student, every decision, re-ranking the top K candidates; V_img read at the poses x_tau.
    - "route" (vistav2 only): the term on the first beam layer, one imagined candidate per target (the K best
      targets) continued 3 m along its route with the long-stride world model, every 4th decision; V_img
      read over the cells the imagined frames see along the route (route discount 0.8 per metre); weight
      l1 = 20, no sigma_A gate. The fusion was tuned on val_seen at the decision level
      (benchmarks/imagination_decisions/, rule `long_r3:route_g0.8:none:l1=20:theta=1`) and measured closed
      loop against vlfm (benchmarks/results/closed_loop/vistav2_long/).
    """
    if variant not in TERM_VARIANTS:
        raise ConfigError(f"no imagination term for variant {variant!r}; known: {', '.join(TERM_VARIANTS)}")
    preset = DEFAULT_PRESETS[variant] if preset is None else preset
    if preset not in PRESETS:
        raise ConfigError(f"imagination preset must be one of {', '.join(PRESETS)}, got {preset!r}")
    # vista uses no uncertainty (no gate, no spread cue): one sample per candidate is all it needs
    samples = 1 if variant == "vista" else 2
    if preset == "near":
        return ImaginationTermConfig(variant=variant, samples=samples)
    if variant != "vistav2":
        raise ConfigError(
            f"imagination preset {preset!r} reads V_img along the route: vistav2 only, not {variant!r}"
        )
    fusion = FusionConfig(reading="route", route_gamma=0.8, l1=20.0, theta=1.0)
    return ImaginationTermConfig(
        variant=variant, samples=samples, layer="first", reach=3.0, imagine_every=4, fusion=fusion
    )


def build_score_term(variant: str, config: ImaginationTermConfig | None = None) -> ImaginationTerm:
    """The imagination ScoreTerm of `variant` ("vista" / "vistav2") with the shipped weights.

    Raises CheckpointError naming the file when the world-model weights are missing or broken, and
    RobotNavError when the language scorer cannot load (the runner then falls back to the next variant).
    """
    from robot_nav.agent.agent import variant_config

    if variant not in TERM_VARIANTS:
        raise ConfigError(f"no imagination term for variant {variant!r}; known: {', '.join(TERM_VARIANTS)}")
    cfg = config or default_term_config(variant)
    if cfg.variant != variant:
        raise ConfigError(f"ImaginationTermConfig.variant {cfg.variant!r} != requested {variant!r}")
    path = cfg.weights_path()
    if not path.is_file():
        raise CheckpointError(
            f"world-model weights {path} do not exist (train and export them, docs/world_model.md)"
        )
    from robot_nav.imagination.checkpoint import load_world_model
    from robot_nav.imagination.rollout import inference_dtype

    wm = load_world_model(
        path, sample_steps=cfg.sample_steps, dtype=inference_dtype(cfg.bf16), attention=cfg.attention
    )
    try:
        from robot_nav.language.text import shared_text_encoder
        from robot_nav.language.vision import LanguageScorer

        scorer = LanguageScorer.from_weights(text_encoder=shared_text_encoder())
        text_encoder = shared_text_encoder()
    except ImportError as exc:
        raise RobotNavError(f"language scorer unavailable for the imagination term: {exc}") from exc
    head = None
    if variant == "vistav2":
        head_path = cfg.head_path()
        if head_path.is_file() or cfg.head_weights or os.environ.get(HEAD_WEIGHTS_ENV):
            head, _ = load_head(head_path)
        else:
            head = I2VHead()
            head.source = f"default parameters ({head_path.name} not found)"
    agent_cfg = variant_config(variant)
    final = agent_cfg.planner.horizon * agent_cfg.planner.beam_layers
    if final != cfg.final_actions or agent_cfg.planner.horizon != cfg.first_actions:
        cfg = _replace(cfg, final_actions=final, first_actions=agent_cfg.planner.horizon)
    return ImaginationTerm(cfg, wm, scorer, text_encoder, prior=agent_cfg.prior, head=head)


def _replace(cfg: ImaginationTermConfig, **kw: object) -> ImaginationTermConfig:
    import dataclasses

    return dataclasses.replace(cfg, **kw)


__all__ = [
    "DEFAULT_PRESETS",
    "FRAME_SOURCES",
    "LAYERS",
    "PRESETS",
    "SELECTIONS",
    "ImaginationDebug",
    "ImaginationTerm",
    "ImaginationTermConfig",
    "OracleFrames",
    "build_score_term",
    "default_term_config",
    "select_candidates",
]
