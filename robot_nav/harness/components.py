"""The learned components a run needs, loaded once per process: `ComponentRegistry`.

Variants come from a registry (`VARIANT_PREFERENCE` over `robot_nav.agent.VARIANTS`): "best available" is
the most preferred registered variant whose components (language reasoner, imagination term) load here,
never an if-chain. The language reasoner, when it loads, is given to *every* variant for goal grounding
(the shared stop rule); only `vlfm`+ also score with V_prior (see docs/agent.md).

A registry holds what it loaded and the SHA-256 of every weights file it read (results name the weights
they came from). `shared_components()` is the registry of this process (eval workers reuse it across
episodes); tests and benchmarks may build their own, or register their own loaders.
"""

from __future__ import annotations

import hashlib
from collections.abc import Callable
from functools import cache, lru_cache
from pathlib import Path
from typing import Any

from robot_nav.agent.agent import VARIANTS, Agent, AgentConfig
from robot_nav.agent.planner import PlannerLimits
from robot_nav.errors import ConfigError, RobotNavError
from robot_nav.harness.config import VARIANT_PREFERENCE, ImaginationOptions, check_localization
from robot_nav.harness.overrides import localized_config

# loader(registry, variant, goal_signal, imagination options) -> the component, or RobotNavError saying why
# it is missing
ComponentLoader = Callable[["ComponentRegistry", str, "str | None", "ImaginationOptions | None"], Any]


@lru_cache(maxsize=8)
def _file_sha(path: str, mtime_ns: int) -> str:
    del mtime_ns  # cache key only
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()[:12]


def file_fingerprint(path: Path) -> str:
    """SHA-256 (12 hex) of a weights file (cached on its path and modification time)."""
    return _file_sha(str(path), path.stat().st_mtime_ns)


def load_reasoner(
    registry: ComponentRegistry, variant: str, goal_signal: str | None, options: ImaginationOptions | None
) -> Any:
    """The language room's reasoner with its shipped weights (CheckpointError / RobotNavError if missing);
    `goal_signal` overrides PriorConfig.goal_signal (None: the default)."""
    del variant, options  # one reasoner for every variant
    try:
        from robot_nav.language.prior import LanguageReasoner, PriorConfig
        from robot_nav.language.vision import default_weights_path
    except ImportError as exc:
        raise RobotNavError(f"language reasoner unavailable: {exc}") from exc
    config = PriorConfig() if goal_signal is None else PriorConfig(goal_signal=goal_signal)
    reasoner = LanguageReasoner.from_weights(config=config)
    try:  # fingerprint of the weights just loaded
        registry.reasoner_weights["language"] = file_fingerprint(default_weights_path())
    except OSError:
        pass
    return reasoner


def load_imagination(
    registry: ComponentRegistry, variant: str, goal_signal: str | None, options: ImaginationOptions | None
) -> Any:
    """The imagination ScoreTerm of `variant` (`robot_nav.agent.imagination_term`), with `options` (None /
    defaults: the shipped term config) applied."""
    del goal_signal
    from robot_nav.agent import imagination_term

    if options is None or options.is_default():
        term = imagination_term.build_score_term(variant)
    else:
        base = imagination_term.default_term_config(variant, options.preset)
        term = imagination_term.build_score_term(variant, options.apply(base, variant))
    shas: dict[str, str] = {}
    cfg = term.config
    paths = {"world_model": cfg.weights_path()}
    if variant == "vistav2":  # only the full method uses the I2V head
        paths["i2v_head"] = cfg.head_path()
    for name, p in paths.items():
        try:
            shas[name] = file_fingerprint(Path(p))
        except OSError:
            pass
    registry.term_weights[variant] = shas
    return term


def default_loaders() -> dict[str, ComponentLoader]:
    """Component name -> loader of the shipped components."""
    return {"reasoner": load_reasoner, "imagination": load_imagination}


class ComponentRegistry:
    """Loads each component once (per variant / goal signal / options) and remembers its weights' hashes."""

    def __init__(self, loaders: dict[str, ComponentLoader] | None = None) -> None:
        self.loaders: dict[str, ComponentLoader] = dict(loaders) if loaders is not None else default_loaders()
        # (component, variant or, for the reasoner, its goal signal) -> loaded object or the error
        self._cache: dict[tuple[str, str], Any] = {}
        self.reasoner_weights: dict[str, str] = {}  # "language" -> SHA-256 (12 hex)
        self.term_weights: dict[str, dict[str, str]] = {}  # variant -> {"world_model": sha, "i2v_head": sha}

    def load(
        self,
        name: str,
        variant: str,
        goal_signal: str | None = None,
        imagination: ImaginationOptions | None = None,
    ) -> Any:
        """Component `name` for `variant` (the reasoner: shared by all variants, one per `goal_signal`; the
        imagination term: one per variant and `imagination` options); RobotNavError if unavailable."""
        if name not in self.loaders:
            raise ConfigError(f"unknown component {name!r}; known: {', '.join(sorted(self.loaders))}")
        if name == "reasoner":
            key = (name, goal_signal or "")
        elif imagination is not None and not imagination.for_variant(variant).is_default():
            imagination = imagination.for_variant(variant)
            key = (name, f"{variant}@{imagination.key()}")
        else:
            key = (name, variant)
        if key not in self._cache:
            try:
                self._cache[key] = self.loaders[name](self, variant, goal_signal, imagination)
            except (RobotNavError, ImportError, OSError) as exc:
                self._cache[key] = RobotNavError(f"{type(exc).__name__}: {exc}")
        value = self._cache[key]
        if isinstance(value, RobotNavError):
            raise value
        return value

    def weights_fingerprint(self, reasoner: Any, variant: str | None = None) -> dict[str, str]:
        """Component -> SHA-256 (12 hex) of the weights a run used: "language" (when it has a reasoner) and,
        for an imagination variant, "world_model" (+ "i2v_head" for vistav2)."""
        out = dict(self.reasoner_weights) if reasoner is not None else {}
        if variant is not None:
            out.update(self.term_weights.get(variant, {}))
        return out

    def best_available_variant(self) -> tuple[str, tuple[str, ...]]:
        """(the most preferred variant whose components load here, notes on the ones skipped)."""
        notes = []
        for name in preferred_variants():
            try:
                for comp in variant_requirements(VARIANTS[name]):
                    self.load(comp, name)
            except RobotNavError as exc:
                notes.append(f"variant {name!r} skipped: {exc}")
                continue
            return name, tuple(notes)
        raise ConfigError("no agent variant can run here: " + "; ".join(notes))

    def build_agent(
        self,
        variant: str,
        limits: PlannerLimits,
        grounding: bool = True,
        goal_signal: str | None = None,
        localization: str = "scan_match",
        imagination: ImaginationOptions | None = None,
        agent_config: Callable[[AgentConfig], AgentConfig] | None = None,
    ) -> tuple[Agent, str, tuple[str, ...]]:
        """(Agent of `variant`, grounding mode, notes). Required components must load (else RobotNavError);
        the reasoner (with goal channel `goal_signal`, None = its default) is also given to variants that do
        not score with it, for the shared stop rule. `localization` (LOCALIZATIONS): "odometry" turns the
        variant's scan matching off; `imagination` overrides the imagination term's config;
        `agent_config` maps the variant's config to the one the agent is built with
        (RunHooks.agent_config)."""
        check_localization(localization)
        config = localized_config(variant, localization)
        if agent_config is not None:
            config = agent_config(config)
            if not isinstance(config, AgentConfig):
                raise ConfigError(
                    f"RunHooks.agent_config must return an AgentConfig, got {type(config).__name__}"
                )
        notes: list[str] = []
        required = variant_requirements(config)
        for comp in required:
            try:
                self.load(comp, variant, goal_signal, imagination)
            except RobotNavError as exc:
                raise RobotNavError(f"variant {variant!r} cannot run here: {exc}") from None
        reasoner = None
        if config.point_goal is not None:  # the goal position is given: no language at all
            notes.append("point goal: the goal position is given, no language reasoner")
        elif grounding or "reasoner" in required:
            try:
                reasoner = self.load("reasoner", variant, goal_signal)
            except RobotNavError as exc:
                notes.append(f"no goal grounding (the stop rule only has its step/frontier limits): {exc}")
        else:
            notes.append(
                "goal grounding turned off (--no-grounding): the stop rule only has its step/frontier limits"
            )
        term = self.load("imagination", variant, imagination=imagination) if config.use_imagination else None
        agent = Agent(config, limits, reasoner=reasoner, imagination=term)
        return agent, ("language" if reasoner is not None else "none"), tuple(notes)


@cache
def shared_components() -> ComponentRegistry:
    """The registry of this process (created on first use)."""
    return ComponentRegistry()


def variant_requirements(config: AgentConfig) -> tuple[str, ...]:
    """Components a variant cannot run without (keys of the registry's loaders)."""
    req = []
    if config.prior is not None:
        req.append("reasoner")
    if config.use_imagination:
        req.append("imagination")
    return tuple(req)


def preferred_variants() -> tuple[str, ...]:
    """Registered variants, most preferred first (without the point-goal ceilings)."""
    known = [v for v in VARIANT_PREFERENCE if v in VARIANTS]
    rest = sorted(v for v in VARIANTS if v not in known and VARIANTS[v].point_goal is None)
    return tuple(known + rest)  # point-goal ceilings need an episode's goal: never a default


__all__ = [
    "ComponentLoader",
    "ComponentRegistry",
    "default_loaders",
    "file_fingerprint",
    "preferred_variants",
    "shared_components",
    "variant_requirements",
]
