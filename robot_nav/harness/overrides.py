"""Agent-config overrides: `SECTION.FIELD=VALUE` items (`robot-nav run` / `eval --set`, `RunConfig.overrides`,
`EvalConfig.overrides`) applied to the variant's `AgentConfig` before the agent is built.

    planner.squeeze_margin=None      # a field of a section: the text parsed to the field's type
    planner.branch_offsets=0.0,0.4   # a tuple field: comma-separated (or "(0.0, 0.4)")
    stall_guard=true                 # a top-level field
    escape=on                        # an optional section (None = off) switched on at its defaults
    route=None                       # ... or off

VALUE is parsed to the field's annotated type: int, float, bool (true / false / 1 / 0, any case), str,
`X | None` ("None", "none" or "null" = None), tuples (`tuple[float, ...]`, `tuple[float, float]`) and
Literals. A path may go deeper than one section (`a.b.c=...`). The whole-section items (`escape=on`) apply
before the field items, so the order of the items does not matter; a key given twice, a field of a section
switched off in the same items, a field of a section the variant has off (switch it on first:
`--set escape=on`), an unknown section or field, a value that does not parse or that the config's own
checks refuse: ConfigError naming the item. `variant` and the `localization` section as a whole are set by
`--variant` / `--localization`, not here.

`parse_overrides` validates the items against the types (no variant needed); `apply_overrides` applies them
to one variant's config; `overrides_record` is their JSON form, as recorded in eval_config.json and in
every result record (`overrides`: key -> value, "on" for a section switched on).
"""

from __future__ import annotations

import dataclasses
import types
import typing
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

from robot_nav.agent.agent import AgentConfig, variant_config
from robot_nav.errors import ConfigError
from robot_nav.mapping.scan_match import ScanMatchConfig

ON = "on"  # the value of a whole optional section switched on at its defaults
_NONE_WORDS = ("none", "null")
_TRUE_WORDS = ("true", "1")
_FALSE_WORDS = ("false", "0")
_OFF_WORDS = (*_NONE_WORDS, "off")
# set by their own options, not by --set
_RESERVED: dict[str, str] = {"variant": "--variant", "localization": "--localization"}


@dataclass(frozen=True)
class Override:
    """One parsed item: the attribute path into AgentConfig and the value (ON: a section at its defaults)."""

    path: tuple[str, ...]
    value: Any
    text: str  # the item as given

    @property
    def key(self) -> str:
        return ".".join(self.path)


def _is_optional(tp: Any) -> bool:
    return _is_union(tp) and type(None) in typing.get_args(tp)


def _is_union(tp: Any) -> bool:
    return typing.get_origin(tp) in (typing.Union, types.UnionType)


def _non_none(tp: Any) -> Any:
    """`X` of `X | None` (a union of several types stays the union)."""
    if not _is_union(tp):
        return tp
    args = tuple(a for a in typing.get_args(tp) if a is not type(None))
    return args[0] if len(args) == 1 else typing.Union[args]  # noqa: UP007 (built from a tuple)


def _section_type(tp: Any) -> type | None:
    """The dataclass of a section field (`X` or `X | None`), else None."""
    inner = _non_none(tp)
    return inner if isinstance(inner, type) and dataclasses.is_dataclass(inner) else None


def _field_type(cls: type, name: str, where: str, item: str) -> Any:
    hints = typing.get_type_hints(cls)
    names = [f.name for f in dataclasses.fields(cls)]
    if name not in names:
        raise ConfigError(f"--set {item}: {where} has no field {name!r}; known: {', '.join(names)}")
    return hints[name]


def _parse_value(text: str, tp: Any, item: str) -> Any:
    """`text` as a value of type `tp` (ConfigError naming `item` and the type otherwise)."""
    raw = text.strip()
    if _is_optional(tp):
        if raw.lower() in _NONE_WORDS:
            return None
        tp = _non_none(tp)
    bad = ConfigError(f"--set {item}: {raw!r} is not of type {_type_name(tp)}")
    origin = typing.get_origin(tp)
    if tp is bool:
        if raw.lower() in _TRUE_WORDS:
            return True
        if raw.lower() in _FALSE_WORDS:
            return False
        raise bad
    if tp is int:
        try:
            return int(raw)
        except ValueError:
            raise bad from None
    if tp is float:
        try:
            return float(raw)
        except ValueError:
            raise bad from None
    if tp is str:
        if len(raw) >= 2 and raw[0] == raw[-1] and raw[0] in "'\"":
            return raw[1:-1]
        return raw
    if origin is typing.Literal:
        choices = typing.get_args(tp)
        for choice in choices:
            try:
                value = _parse_value(raw, type(choice), item)
            except ConfigError:
                continue
            if value == choice:
                return choice
        raise ConfigError(f"--set {item}: {raw!r} is not one of {', '.join(map(repr, choices))}")
    if origin is tuple:
        args = typing.get_args(tp)
        body = raw[1:-1] if raw[:1] in "([" and raw[-1:] in ")]" else raw
        parts = [p for p in (s.strip() for s in body.split(",")) if p]
        if len(args) == 2 and args[1] is Ellipsis:
            elem_types = [args[0]] * len(parts)
        else:
            if len(parts) != len(args):
                raise ConfigError(
                    f"--set {item}: {raw!r} is not of type {_type_name(tp)} ({len(args)} values)"
                )
            elem_types = list(args)
        return tuple(_parse_value(p, t, item) for p, t in zip(parts, elem_types, strict=True))
    raise ConfigError(f"--set {item}: a field of type {_type_name(tp)} cannot be set with --set")


def _type_name(tp: Any) -> str:
    return tp.__name__ if isinstance(tp, type) else str(tp).replace("typing.", "")


def _parse_one(item: str) -> Override:
    if not isinstance(item, str):
        raise ConfigError(f"--set expects SECTION.FIELD=VALUE text, got {item!r}")
    key, eq, text = item.partition("=")
    key = key.strip()
    path = tuple(key.split("."))
    if not eq or not key or not all(path):
        raise ConfigError(f"--set needs SECTION.FIELD=VALUE (or FIELD=VALUE), got {item!r}")
    if len(path) == 1 and path[0] in _RESERVED:
        raise ConfigError(f"--set {item}: {path[0]!r} is set with {_RESERVED[path[0]]}, not --set")
    cls: type = AgentConfig
    where = "AgentConfig"
    for depth, name in enumerate(path):
        tp = _field_type(cls, name, where, item)
        section = _section_type(tp)
        if depth == len(path) - 1:
            if section is None:
                return Override(path, _parse_value(text, tp, item), item)
            if not _is_optional(tp):
                raise ConfigError(
                    f"--set {item}: {key!r} is a section, not optional: set its fields ({key}.FIELD=VALUE)"
                )
            word = text.strip().lower()
            if word == ON:
                return Override(path, ON, item)
            if word in _OFF_WORDS:
                return Override(path, None, item)
            raise ConfigError(f"--set {item}: an optional section takes 'on' or 'None', got {text.strip()!r}")
        if section is None:
            raise ConfigError(f"--set {item}: {'.'.join(path[: depth + 1])!r} is not a section")
        cls, where = section, f"section {'.'.join(path[: depth + 1])!r} ({section.__name__})"
    raise AssertionError("unreachable")  # pragma: no cover


def parse_overrides(items: Sequence[str]) -> tuple[Override, ...]:
    """The items parsed and checked against AgentConfig's types, whole sections first, then by key."""
    if isinstance(items, str):
        raise ConfigError(f"overrides must be a sequence of SECTION.FIELD=VALUE items, got {items!r}")
    parsed = [_parse_one(item) for item in items]
    by_key: dict[str, Override] = {}
    for o in parsed:
        if o.key in by_key:
            raise ConfigError(f"--set {o.key} is given twice ({by_key[o.key].text!r}, {o.text!r})")
        by_key[o.key] = o
    for o in parsed:
        for n in range(1, len(o.path)):
            prefix = by_key.get(".".join(o.path[:n]))
            if prefix is not None and prefix.value is None:
                raise ConfigError(f"--set {o.text}: its section is switched off by --set {prefix.text}")
    return tuple(sorted(parsed, key=lambda o: (len(o.path), o.key)))


def _replace(obj: Any, o: Override, depth: int, variant: str) -> Any:
    name = o.path[depth]
    if depth == len(o.path) - 1:
        value = o.value
        section = _section_type(typing.get_type_hints(type(obj))[name])
        if section is not None and value == ON:
            # a section already on is kept as the variant has it; an off one comes on at its defaults
            current = getattr(obj, name)
            value = current if current is not None else section()
        return dataclasses.replace(obj, **{name: value})
    sub = getattr(obj, name)
    if sub is None:
        section = ".".join(o.path[: depth + 1])
        raise ConfigError(
            f"--set {o.text}: {section!r} is off (None) in variant {variant!r}; switch it on first "
            f"(--set {section}=on)"
        )
    return dataclasses.replace(obj, **{name: _replace(sub, o, depth + 1, variant)})


def apply_overrides(config: AgentConfig, overrides: Sequence[Override]) -> AgentConfig:
    """`config` with every override applied (whole sections first); ConfigError naming the item when a
    section is off or the config's own checks refuse the value."""
    for o in sorted(overrides, key=lambda o: (len(o.path), o.key)):
        try:
            config = _replace(config, o, 0, config.variant)
        except ConfigError as exc:
            if str(exc).startswith("--set "):
                raise
            raise ConfigError(f"--set {o.text}: {exc}") from None
        except (TypeError, ValueError) as exc:
            raise ConfigError(f"--set {o.text}: {exc}") from None
    return config


def overrides_record(overrides: Sequence[Override]) -> dict[str, Any]:
    """The JSON form: key -> value (tuples as lists, None as null, "on"), in application order."""
    return {o.key: list(o.value) if isinstance(o.value, tuple) else o.value for o in overrides}


def localized_config(variant: str, localization: str) -> AgentConfig:
    """The registered config of `variant` with the run's localization (harness.config.LOCALIZATIONS):
    "odometry" turns scan matching off, "scan_match" turns it on where the variant has it off."""
    config = variant_config(variant)
    if localization == "odometry":
        return dataclasses.replace(config, localization=None)
    if config.localization is None:
        return dataclasses.replace(config, localization=ScanMatchConfig())
    return config


def checked_overrides(overrides: object, owner: str) -> tuple[str, ...]:
    """`overrides` as a tuple of text items (a list is accepted; a bare string, which would be read
    character by character, or an item that is not text is a ConfigError)."""
    if isinstance(overrides, str) or not isinstance(overrides, tuple | list):
        raise ConfigError(f"{owner}.overrides must be a tuple of SECTION.FIELD=VALUE, got {overrides!r}")
    for item in overrides:
        if not isinstance(item, str):
            raise ConfigError(f"{owner}.overrides items must be SECTION.FIELD=VALUE texts, got {item!r}")
    return tuple(overrides)


def check_overrides(items: Sequence[str], variants: Sequence[str], localization: str) -> None:
    """ConfigError unless `items` parse and apply to every one of `variants` (with `localization`)."""
    parsed = parse_overrides(items)
    if parsed:
        for v in variants:
            apply_overrides(localized_config(v, localization), parsed)


def overrides_hook(
    items: Sequence[str], then: Callable[[AgentConfig], AgentConfig] | None = None
) -> Callable[[AgentConfig], AgentConfig] | None:
    """A RunHooks.agent_config that applies `items`, then `then` (None: no items and no `then`)."""
    parsed = parse_overrides(items)
    if not parsed:
        return then
    if then is None:
        return lambda c: apply_overrides(c, parsed)
    return lambda c: then(apply_overrides(c, parsed))


__all__ = [
    "ON",
    "Override",
    "apply_overrides",
    "check_overrides",
    "checked_overrides",
    "localized_config",
    "overrides_hook",
    "overrides_record",
    "parse_overrides",
]
