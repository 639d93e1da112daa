"""Run configuration: `RunConfig` (one closed-loop run) and `ImaginationOptions` (overrides of the
imagination term for sweeps and tuning). `EvalConfig` (robot_nav.harness.evaluate) embeds a RunConfig."""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from robot_nav.agent.agent import VARIANTS, variant_config
from robot_nav.errors import ConfigError
from robot_nav.harness.overrides import check_overrides, checked_overrides
from robot_nav.robot.spec import RobotConfig
from robot_nav.sim.config import SimConfig
from robot_nav.tasks.splits import DEFAULT_SPLIT

# Preference order of "best available" (most preferred first). Names not registered in agent.VARIANTS are
# skipped; registered variants missing here come last, in name order.
VARIANT_PREFERENCE: tuple[str, ...] = ("vistav2", "vista", "vlfm", "frontier")


# ================================================================================================ config
@dataclass(frozen=True)
class RunConfig:
    robot_urdf: Path | None = None  # robot URDF; None = our robot (robots/rn_diffbot)
    robot: RobotConfig = field(default_factory=RobotConfig)  # overrides of the URDF's values (units inside)
    scene: str | None = None  # scene name/path; None = the episode's scene
    episode_id: str | None = None  # episode of `split`; None (and no instruction) = a default shipped episode
    instruction: str | None = None  # free-text instruction (no goal: no metrics); exclusive with episode_id
    split: str = DEFAULT_SPLIT  # [-] split the episode is looked up in
    variant: str | None = None  # agent variant; None = best available here
    seed: int = 0  # [-] seed of the odometry noise (the only randomness of a run)
    max_steps: int = 500  # [decisions] step limit (the stop rule's limit is min(this, its own))
    sim: SimConfig = field(default_factory=lambda: SimConfig(render_segmentation=False))
    rrd_path: Path | None = None  # Rerun recording to write
    json_path: Path | None = None  # result JSON to write
    record_every: int = 1  # [decisions] log maps/candidates every n-th decision (control series always)
    grounding: bool = (
        True  # give the language reasoner (if it loads) to variants not scoring with it (stop rule)
    )
    realtime: bool = False  # wall-clock loop: planner in its own thread (robot_nav.agent.realtime)
    guard: bool = False  # depth-based safety guard below the planner (robot_nav.robot.guard)
    # the reasoner's goal channel (language.prior.PriorConfig.goal_signal); None = its default
    goal_signal: str | None = None
    localization: str = "scan_match"  # [-] LOCALIZATIONS: pose the agent maps with
    # overrides of the imagination term (vista / vistav2) for sweeps and tuning; other variants ignore them
    imagination_options: ImaginationOptions = field(default_factory=lambda: ImaginationOptions())
    # agent-config overrides, "SECTION.FIELD=VALUE" (--set; robot_nav.harness.overrides), applied to the
    # variant's AgentConfig before the agent is built (before RunHooks.agent_config)
    overrides: tuple[str, ...] = ()
    # [threads] torch intra-op threads of `robot-nav run` (run_episode_cli; eval workers always use 1): 1 =
    # as eval's workers, the world model's sums in one order on any machine, so a run's path does not
    # depend on the core count; 0 = torch's default (all cores: faster rollouts, bf16 sums in another
    # order, other last bits and possibly another path)
    torch_threads: int = 1

    def __post_init__(self) -> None:
        check_goal_signal(self.goal_signal)
        check_localization(self.localization)
        object.__setattr__(self, "overrides", checked_overrides(self.overrides, "RunConfig"))
        if not isinstance(self.imagination_options, ImaginationOptions):
            raise ConfigError(
                "RunConfig.imagination_options must be an ImaginationOptions, got "
                f"{type(self.imagination_options).__name__}"
            )
        if self.episode_id is not None and self.instruction is not None:
            raise ConfigError("give at most one of --episode ID and --instruction TEXT")
        if self.instruction is not None and (
            not isinstance(self.instruction, str) or not self.instruction.strip()
        ):
            raise ConfigError(f"--instruction must be non-empty text, got {self.instruction!r}")
        if self.instruction is not None:
            from robot_nav.tasks.episodes import instruction_length_problem

            problem = instruction_length_problem(self.instruction)
            if problem is not None:
                raise ConfigError(f"--instruction: {problem}")
        for name in ("seed", "max_steps", "record_every", "torch_threads"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int):
                raise ConfigError(f"RunConfig.{name} must be an int, got {value!r}")
        if self.max_steps < 1:
            raise ConfigError(f"--max-steps must be >= 1, got {self.max_steps}")
        if self.record_every < 1:
            raise ConfigError(f"RunConfig.record_every must be >= 1, got {self.record_every}")
        if self.seed < 0:
            raise ConfigError(f"--seed must be >= 0, got {self.seed}")
        if self.torch_threads < 0:
            raise ConfigError(f"--threads must be >= 0 (0: torch's default), got {self.torch_threads}")
        if not isinstance(self.robot, RobotConfig):
            raise ConfigError(f"RunConfig.robot must be a RobotConfig, got {type(self.robot).__name__}")
        if not isinstance(self.sim, SimConfig):
            raise ConfigError(f"RunConfig.sim must be a SimConfig, got {type(self.sim).__name__}")
        if self.variant is not None and self.variant not in VARIANTS:
            variant_config(self.variant)  # ConfigError naming the known variants
        # the types always; the values against the variant's config when it is known (None: when built)
        known = (self.variant,) if self.variant is not None else ()
        check_overrides(self.overrides, known, self.localization)


IMAGINATION_SELECTIONS = ("top", "per_target")  # = agent.imagination_term.SELECTIONS (tested)
IMAGINATION_FRAMES = ("model", "oracle")  # = agent.imagination_term.FRAME_SOURCES (tested)
IMAGINATION_LAYERS = ("final", "first")  # = agent.imagination_term.LAYERS (tested)
IMAGINATION_PRESETS = ("near", "route")  # = agent.imagination_term.PRESETS (tested)
IMAGINATION_READINGS = ("poses", "route")  # = value.fusion.READINGS (tested)
IMAGINATION_SCALES = ("none", "gap")  # = value.fusion.TARGET_SCALES (tested)
IMAGINATION_ATTENTIONS = ("sdpa", "bmm")  # = imagination.cdit.ATTENTION_KERNELS (tested)


def _is_number(x: object) -> bool:
    """An int or float that is not a bool (NaN passes: the range checks after it reject NaN)."""
    return isinstance(x, int | float) and not isinstance(x, bool)


# ImaginationOptions fields that set the ImaginationTermConfig field of the same name as they are
_TERM_FIELDS: tuple[str, ...] = (
    "selection", "sample_steps", "layer", "reach", "decode_every", "attention", "weights", "imagine_every",
    "head_weights",
)  # fmt: skip
# ImaginationOptions fields only vistav2 reads (vista has no gate, no value map, no I2V head and only the
# "near" preset)
_VISTAV2_ONLY: tuple[str, ...] = ("preset", "gate_theta", "reading", "route_gamma", "head_weights")


@dataclass(frozen=True)
class ImaginationOptions:
    """Overrides of the imagination term's config for `run` / `eval` (sweeps, val_seen tuning). None = the
    shipped value. Variants without an imagination term ignore them; vista ignores the gate."""

    # [-] the shipped term config the other overrides apply to (agent.imagination_term.PRESETS): "near" (the
    # final beam layer, the short-stride model) or "route" (vistav2's default: 3 m along each target's route)
    preset: str | None = None
    gate_theta: float | None = None  # [-] vistav2's sigma_A gate percentile (FusionConfig.theta), in [0, 1]
    selection: str | None = None  # [-] which candidates are imagined (ImaginationTermConfig.selection)
    l1: float | None = None  # [-] weight of the imagination term (FusionConfig.l1), >= 0
    sample_steps: int | None = None  # [steps] student sampler's denoising steps, >= 1; None = checkpoint's
    # where the imagined frames come from: "model" (the world model, default) or "oracle" (the true frames
    # at the imagined camera poses, rendered by the simulator: privileged, refused on any other driver)
    frames: str = "model"
    reading: str | None = None  # [-] where V_img is read (FusionConfig.reading: poses | route)
    layer: str | None = (
        None  # [-] the beam layer the term acts on (ImaginationTermConfig.layer: final | first)
    )
    target_scale: str | None = None  # [-] FusionConfig.target_scale: none | gap
    route_gamma: float | None = None  # [1/m] FusionConfig.route_gamma, in (0, 1]
    reach: float | None = None  # [m] ImaginationTermConfig.reach (layer "first": imagine this far along
    #                             each target's route), in [0, 20]
    decode_every: int | None = None  # [model steps] ImaginationTermConfig.decode_every (1 = every step)
    attention: str | None = None  # [-] the world model's attention kernel (ImaginationTermConfig.attention)
    imagine_every: int | None = None  # [decisions] ImaginationTermConfig.imagine_every (layer "first")
    weights: str | None = None  # world-model file (ImaginationTermConfig.weights); None = the shipped default
    head_weights: str | None = None  # I2V head file (ImaginationTermConfig.head_weights); None = the shipped

    def __post_init__(self) -> None:
        if self.weights is not None and (not isinstance(self.weights, str) or not self.weights.strip()):
            raise ConfigError(f"--world-model must be a file path, got {self.weights!r}")
        head = self.head_weights
        if head is not None and (not isinstance(head, str) or not head.strip()):
            raise ConfigError(f"--i2v-head must be a file path, got {head!r}")
        theta = self.gate_theta
        if theta is not None:
            if not _is_number(theta) or not 0.0 <= theta <= 1.0:  # NaN fails the range
                raise ConfigError(f"--gate-theta must be a number in [0, 1] (a percentile), got {theta!r}")
        if self.selection is not None and self.selection not in IMAGINATION_SELECTIONS:
            raise ConfigError(
                f"--imagination-selection must be one of {', '.join(IMAGINATION_SELECTIONS)}, "
                f"got {self.selection!r}"
            )
        l1 = self.l1
        if l1 is not None:
            if not _is_number(l1) or not (math.isfinite(l1) and l1 >= 0.0):
                raise ConfigError(f"--imagination-l1 must be a finite number >= 0, got {l1!r}")
        steps = self.sample_steps
        if steps is not None and (not isinstance(steps, int) or isinstance(steps, bool) or steps < 1):
            raise ConfigError(f"--sample-steps must be an int >= 1, got {steps!r}")
        for name, flag, choices in (
            ("preset", "--imagination-preset", IMAGINATION_PRESETS),
            ("frames", "--imagination-frames", IMAGINATION_FRAMES),
            ("reading", "--imagination-reading", IMAGINATION_READINGS),
            ("layer", "--imagination-layer", IMAGINATION_LAYERS),
            ("target_scale", "--imagination-scale", IMAGINATION_SCALES),
            ("attention", "--imagination-attention", IMAGINATION_ATTENTIONS),
        ):
            value = getattr(self, name)
            if (value is not None or name == "frames") and value not in choices:
                raise ConfigError(f"{flag} must be one of {', '.join(choices)}, got {value!r}")
        g = self.route_gamma
        if g is not None:
            if not _is_number(g) or not 0.0 < g <= 1.0:
                raise ConfigError(f"--imagination-route-gamma must be a number in (0, 1], got {g!r}")
        r = self.reach
        if r is not None:
            if not _is_number(r) or not 0.0 <= r <= 20.0:
                raise ConfigError(f"--imagination-reach must be a number of metres in [0, 20], got {r!r}")
        n = self.decode_every
        if n is not None and (not isinstance(n, int) or isinstance(n, bool) or n < 1):
            raise ConfigError(f"--imagination-decode-every must be an int >= 1, got {n!r}")
        n = self.imagine_every
        if n is not None and (not isinstance(n, int) or isinstance(n, bool) or n < 1):
            raise ConfigError(f"--imagination-every must be an int >= 1, got {n!r}")

    @classmethod
    def from_mapping(cls, mapping: Any, where: str = "imagination options") -> ImaginationOptions:
        """Options from a JSON object of field names (benchmark CLIs); a ConfigError names any unknown key
        or a value that is not an object."""
        if mapping is None:
            return cls()
        if not isinstance(mapping, dict):
            raise ConfigError(f"{where} must be a JSON object of field names, got {mapping!r}")
        known = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(str(k) for k in mapping if k not in known)
        if unknown:
            raise ConfigError(
                f"{where}: unknown field(s) {', '.join(unknown)}; known: {', '.join(sorted(known))}"
            )
        return cls(**mapping)

    def is_default(self) -> bool:
        return self == ImaginationOptions()

    def for_variant(self, variant: str) -> ImaginationOptions:
        """Only the overrides `variant` uses (vista has no gate, no value map to read and no I2V head)."""
        if variant == "vistav2":
            return self
        return dataclasses.replace(self, **dict.fromkeys(_VISTAV2_ONLY))

    def key(self) -> str:
        """A stable text form of the overrides set (component cache key; the default frames are not named)."""
        items = sorted(dataclasses.asdict(self).items())
        return ",".join(
            f"{k}={v!r}" for k, v in items if v is not None and not (k == "frames" and v == "model")
        )

    def apply(self, config: Any, variant: str) -> Any:
        """`config` (an ImaginationTermConfig) with these overrides applied (the gate, the reading and the
        route discount only for vistav2: `for_variant`)."""
        o = self.for_variant(variant)
        term = {name: getattr(o, name) for name in _TERM_FIELDS if getattr(o, name) is not None}
        if "reach" in term:
            term["reach"] = float(term["reach"])
        if o.frames != "model":
            term["frames"] = o.frames
        fusion: dict[str, Any] = {}
        if o.l1 is not None:
            fusion["l1"] = float(o.l1)
        if o.target_scale is not None:
            fusion["target_scale"] = o.target_scale
        if o.gate_theta is not None:
            fusion["theta"] = float(o.gate_theta)
        if o.reading is not None:
            fusion["reading"] = o.reading
        if o.route_gamma is not None:
            fusion["route_gamma"] = float(o.route_gamma)
        return dataclasses.replace(config, **term, fusion=dataclasses.replace(config.fusion, **fusion))


# RunConfig.localization: "scan_match" = odometry corrected against the map (robot_nav.mapping.scan_match);
# "odometry" = raw wheel odometry (no correction)
LOCALIZATIONS: tuple[str, ...] = ("scan_match", "odometry")


def check_localization(localization: str) -> None:
    """ConfigError unless `localization` is one of LOCALIZATIONS."""
    if localization not in LOCALIZATIONS:
        raise ConfigError(f"--localization must be one of {', '.join(LOCALIZATIONS)}, got {localization!r}")


def check_goal_signal(goal_signal: str | None) -> None:
    """ConfigError unless `goal_signal` is None or one of language.prior.GOAL_SIGNALS."""
    from robot_nav.language.prior import GOAL_SIGNALS

    if goal_signal is not None and goal_signal not in GOAL_SIGNALS:
        raise ConfigError(f"--goal-signal must be one of {', '.join(GOAL_SIGNALS)}, got {goal_signal!r}")
