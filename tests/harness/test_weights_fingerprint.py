"""Run results name the weights they came from, imagination variants included.

python -m pytest tests/harness/test_weights_fingerprint.py -q
"""

from __future__ import annotations

import hashlib
import math

import pytest

from robot_nav.harness.components import ComponentRegistry

REG = ComponentRegistry()  # one registry for this module: loads are cached in it


def _sha(path) -> str:
    return hashlib.sha256(open(path, "rb").read()).hexdigest()[:12]


@pytest.mark.parametrize("variant", ["vista", "vistav2"])
def test_imagination_variants_fingerprint_world_model_and_head(variant: str) -> None:
    try:
        term = REG.load("imagination", variant)
    except Exception as exc:  # the shipped weights are part of the repo: say why they do not load
        pytest.fail(f"imagination term for {variant} does not load: {exc}")
    fp = REG.weights_fingerprint(None, variant)
    assert fp["world_model"] == _sha(term.config.weights_path())
    if variant == "vistav2":
        assert fp["i2v_head"] == _sha(term.config.head_path())
    else:
        assert "i2v_head" not in fp  # vista does not use the head
    assert "world_model" not in REG.weights_fingerprint(None, "vlfm")  # no imagination, no world-model file


def test_imagination_options_give_their_own_term_and_are_validated() -> None:
    from robot_nav.agent.imagination_term import SELECTIONS
    from robot_nav.errors import ConfigError
    from robot_nav.harness.cli import IMAGINATION_SELECTION_CHOICES
    from robot_nav.harness.config import IMAGINATION_SELECTIONS, ImaginationOptions, RunConfig

    assert IMAGINATION_SELECTION_CHOICES == IMAGINATION_SELECTIONS == SELECTIONS
    default = REG.load("imagination", "vistav2")
    opts = ImaginationOptions(gate_theta=0.3, selection="per_target", l1=4.0)
    swept = REG.load("imagination", "vistav2", imagination=opts)
    assert swept is not default and swept is REG.load("imagination", "vistav2", imagination=opts)
    assert (swept.config.fusion.theta, swept.config.selection, swept.config.fusion.l1) == (
        0.3,
        "per_target",
        4.0,
    )
    assert (default.config.fusion.theta, default.config.selection, default.config.fusion.l1) == (
        1.0,
        "top",
        20.0,
    )  # the "route" preset
    assert swept.config.fusion.beta == default.config.fusion.beta  # the rest stays the shipped config
    assert swept.config.sample_steps is None and swept.wm.sample_steps == default.wm.sample_steps == 2
    fast = REG.load("imagination", "vistav2", imagination=ImaginationOptions(sample_steps=1))
    assert fast.config.sample_steps == 1 and fast.wm.sample_steps == 1
    gate_only = ImaginationOptions(gate_theta=0.3)  # vista has no gate: its shipped term
    assert REG.load("imagination", "vista", imagination=gate_only) is REG.load("imagination", "vista")
    for bad in (
        {"gate_theta": 1.2},
        {"gate_theta": float("nan")},
        {"gate_theta": True},
        {"selection": "best"},
        {"l1": -1.0},
        {"l1": float("inf")},
        {"sample_steps": 0},
        {"sample_steps": 2.0},
        {"sample_steps": True},
    ):
        with pytest.raises(ConfigError, match=r"--gate-theta|--imagination-|--sample-steps"):
            ImaginationOptions(**bad)
    with pytest.raises(ConfigError, match="imagination_options"):
        RunConfig(imagination_options=0.3)  # type: ignore[arg-type]


def test_decision_options_reach_the_term_and_choices_agree() -> None:
    """--imagination-frames / -reading / -layer / -scale / -route-gamma: validated, in the cache key (the
    default frames are not), applied to the term config; the CLI's choices are the term's."""
    from robot_nav.agent.imagination_term import FRAME_SOURCES, LAYERS
    from robot_nav.errors import ConfigError
    from robot_nav.harness import cli
    from robot_nav.harness import config as hc
    from robot_nav.harness.config import ImaginationOptions
    from robot_nav.value.fusion import READINGS, TARGET_SCALES

    assert cli.IMAGINATION_FRAMES_CHOICES == hc.IMAGINATION_FRAMES == FRAME_SOURCES
    assert cli.IMAGINATION_LAYER_CHOICES == hc.IMAGINATION_LAYERS == LAYERS
    assert cli.IMAGINATION_READING_CHOICES == hc.IMAGINATION_READINGS == READINGS
    assert cli.IMAGINATION_SCALE_CHOICES == hc.IMAGINATION_SCALES == TARGET_SCALES
    assert ImaginationOptions().is_default() and ImaginationOptions().key() == ""
    assert ImaginationOptions(frames="model").is_default()
    opts = ImaginationOptions(
        frames="oracle",
        reading="route",
        layer="first",
        target_scale="gap",
        route_gamma=0.8,
        reach=2.5,
        decode_every=1,
    )
    assert "frames='oracle'" in opts.key() and "layer='first'" in opts.key()
    term = REG.load("imagination", "vistav2", imagination=opts)
    cfg = term.config
    assert (cfg.frames, cfg.layer, cfg.first_actions, cfg.final_actions) == ("oracle", "first", 4, 8)
    assert (cfg.fusion.reading, cfg.fusion.target_scale, cfg.fusion.route_gamma) == ("route", "gap", 0.8)
    assert cfg.reach == 2.5 and cfg.decode_every == 1
    assert term is not REG.load("imagination", "vistav2")
    vista = opts.for_variant("vista")  # no value map: no reading, no route discount
    assert vista.reading is None and vista.route_gamma is None and vista.frames == "oracle"
    for bad in (
        {"frames": "truth"},
        {"frames": None},
        {"reading": "x_tau"},
        {"layer": "second"},
        {"target_scale": "z"},
        {"route_gamma": 0.0},
        {"route_gamma": 1.5},
        {"reach": -1.0},
        {"reach": math.nan},
        {"reach": True},
        {"decode_every": 0},
        {"decode_every": 1.5},
    ):
        with pytest.raises(ConfigError, match=r"--imagination-"):
            ImaginationOptions(**bad)


def test_attention_option_reaches_the_term_and_choices_agree() -> None:
    from robot_nav.agent.imagination_term import default_term_config
    from robot_nav.errors import ConfigError
    from robot_nav.harness import cli
    from robot_nav.harness import config as hc
    from robot_nav.harness.config import ImaginationOptions
    from robot_nav.imagination.cdit import ATTENTION_KERNELS

    assert cli.IMAGINATION_ATTENTION_CHOICES == hc.IMAGINATION_ATTENTIONS == ATTENTION_KERNELS
    base = default_term_config("vistav2")
    assert base.attention == "bmm"
    opts = ImaginationOptions(attention="sdpa")
    assert not opts.is_default() and "attention='sdpa'" in opts.key()
    assert opts.apply(base, "vistav2").attention == "sdpa"
    assert ImaginationOptions().apply(base, "vistav2").attention == "bmm"
    with pytest.raises(ConfigError, match="--imagination-attention"):
        ImaginationOptions(attention="flash")


@pytest.mark.parametrize(
    ("field", "flag", "name", "path_of"),
    [
        ("weights", "--world-model", "wm_other.pt", "weights_path"),
        ("head_weights", "--i2v-head", "head_other.safetensors", "head_path"),
    ],
)
def test_weights_file_options_reach_the_term_and_the_cli(tmp_path, field, flag, name, path_of) -> None:
    from robot_nav.agent.imagination_term import default_term_config
    from robot_nav.cli import build_parser
    from robot_nav.errors import ConfigError
    from robot_nav.harness.cli import _imagination_options
    from robot_nav.harness.config import ImaginationOptions

    base = default_term_config("vistav2")
    other = str(tmp_path / name)
    opts = ImaginationOptions(**{field: other})
    assert not opts.is_default() and f"{field}={other!r}" in opts.key()
    assert str(getattr(opts.apply(base, "vistav2"), path_of)()) == other
    assert getattr(ImaginationOptions().apply(base, "vistav2"), field) == getattr(base, field)
    args = build_parser().parse_args(
        ["eval", "--variants", "vistav2", "--episodes", "1", flag, other, "--out", "x"]
    )
    assert getattr(_imagination_options(args), field) == other
    assert getattr(_imagination_options(build_parser().parse_args(["run"])), field) is None
    for bad in ("", "  ", 3):
        with pytest.raises(ConfigError, match=flag):
            ImaginationOptions(**{field: bad})


def test_vista_reads_no_i2v_head() -> None:
    from robot_nav.harness.config import ImaginationOptions

    assert ImaginationOptions(head_weights="h.safetensors").for_variant("vista").is_default()
    assert not ImaginationOptions(head_weights="h.safetensors").for_variant("vistav2").is_default()


def test_imagination_every_option_reaches_the_term_and_the_cli() -> None:
    from robot_nav.agent.imagination_term import default_term_config
    from robot_nav.cli import build_parser
    from robot_nav.errors import ConfigError
    from robot_nav.harness.cli import _imagination_options
    from robot_nav.harness.config import ImaginationOptions

    base = default_term_config("vistav2")
    opts = ImaginationOptions(layer="first", imagine_every=4)
    assert opts.apply(base, "vistav2").imagine_every == 4 and "imagine_every=4" in opts.key()
    assert ImaginationOptions().apply(base, "vistav2").imagine_every == base.imagine_every == 4
    assert default_term_config("vistav2", "near").imagine_every == 1
    args = build_parser().parse_args(
        ["eval", "--variants", "vistav2", "--episodes", "1", "--imagination-every", "3", "--out", "x"]
    )
    assert _imagination_options(args).imagine_every == 3
    for bad in (0, 1.5, True):
        with pytest.raises(ConfigError, match="--imagination-every"):
            ImaginationOptions(imagine_every=bad)


def test_imagination_options_from_a_json_object_name_unknown_keys() -> None:
    from robot_nav.errors import ConfigError
    from robot_nav.harness.config import ImaginationOptions

    opts = ImaginationOptions.from_mapping({"layer": "first", "reach": 3.0, "imagine_every": 4})
    assert (opts.layer, opts.reach, opts.imagine_every) == ("first", 3.0, 4)
    assert (
        ImaginationOptions.from_mapping(None) == ImaginationOptions.from_mapping({}) == ImaginationOptions()
    )
    with pytest.raises(ConfigError, match=r"--new-options: unknown field\(s\) every, laye;"):
        ImaginationOptions.from_mapping({"laye": "first", "every": 4}, "--new-options")
    with pytest.raises(ConfigError, match="must be a JSON object"):
        ImaginationOptions.from_mapping(["layer"], "--old-options")
    with pytest.raises(ConfigError, match="--imagination-every"):  # values are validated as usual
        ImaginationOptions.from_mapping({"imagine_every": 0})


def test_presets_are_the_shipped_term_configs_and_route_is_vistav2s_default(monkeypatch) -> None:
    from robot_nav.agent.imagination_term import PRESETS, ImaginationTermConfig, default_term_config
    from robot_nav.cli import build_parser
    from robot_nav.errors import ConfigError
    from robot_nav.harness import cli
    from robot_nav.harness import config as hc
    from robot_nav.harness.cli import _imagination_options
    from robot_nav.harness.config import ImaginationOptions

    monkeypatch.delenv("ROBOT_NAV_WM_WEIGHTS", raising=False)
    assert cli.IMAGINATION_PRESET_CHOICES == hc.IMAGINATION_PRESETS == PRESETS
    route = default_term_config("vistav2")
    assert route == default_term_config("vistav2", "route")
    assert (route.layer, route.reach, route.imagine_every, route.samples) == ("first", 3.0, 4, 2)
    fu = route.fusion
    assert (fu.reading, fu.route_gamma, fu.l1, fu.theta, fu.target_scale) == ("route", 0.8, 20.0, 1.0, "none")
    assert route.weights_path().name == "wm_long.pt"  # along the route: the long-stride model
    near = default_term_config("vistav2", "near")
    assert near == ImaginationTermConfig(variant="vistav2", samples=2)
    assert near.weights_path().name == "wm_student_2step.pt"
    assert default_term_config("vista") == ImaginationTermConfig(variant="vista", samples=1)
    with pytest.raises(ConfigError, match="vistav2 only"):
        default_term_config("vista", "route")
    with pytest.raises(ConfigError, match="preset must be one of near, route"):
        default_term_config("vistav2", "far")
    loaded = REG.load("imagination", "vistav2", imagination=ImaginationOptions(preset="near")).config
    assert loaded == near and REG.load("imagination", "vistav2").config == route
    assert ImaginationOptions(preset="route").for_variant("vista").preset is None  # vista: "near" only
    with pytest.raises(ConfigError, match="--imagination-preset near"):  # the final layer needs its preset
        ImaginationOptions(layer="final").apply(route, "vistav2")
    assert ImaginationOptions(layer="final", preset="near").apply(near, "vistav2").layer == "final"
    args = build_parser().parse_args(["run", "--imagination-preset", "near"])
    assert _imagination_options(args).preset == "near"
    assert _imagination_options(build_parser().parse_args(["run"])).preset is None
    with pytest.raises(ConfigError, match="--imagination-preset"):
        ImaginationOptions(preset="far")


def test_every_imagination_option_has_a_cli_flag() -> None:
    """A new ImaginationOptions field without a `run` / `eval` flag (or one `_imagination_options` does not
    pass on) fails here."""
    import dataclasses

    from robot_nav.cli import build_parser
    from robot_nav.harness.cli import _imagination_options
    from robot_nav.harness.config import ImaginationOptions

    flags = {  # field -> (flag, a non-default value as typed, the parsed value)
        "preset": ("--imagination-preset", "near", "near"),
        "gate_theta": ("--gate-theta", "0.3", 0.3),
        "selection": ("--imagination-selection", "per_target", "per_target"),
        "l1": ("--imagination-l1", "2", 2.0),
        "sample_steps": ("--sample-steps", "1", 1),
        "frames": ("--imagination-frames", "oracle", "oracle"),
        "reading": ("--imagination-reading", "route", "route"),
        "layer": ("--imagination-layer", "first", "first"),
        "target_scale": ("--imagination-scale", "gap", "gap"),
        "route_gamma": ("--imagination-route-gamma", "0.5", 0.5),
        "reach": ("--imagination-reach", "2", 2.0),
        "decode_every": ("--imagination-decode-every", "1", 1),
        "attention": ("--imagination-attention", "sdpa", "sdpa"),
        "imagine_every": ("--imagination-every", "3", 3),
        "weights": ("--world-model", "w.pt", "w.pt"),
        "head_weights": ("--i2v-head", "h.safetensors", "h.safetensors"),
    }
    assert set(flags) == {f.name for f in dataclasses.fields(ImaginationOptions)}
    for command in (["run"], ["eval", "--variants", "vistav2", "--episodes", "1", "--out", "x"]):
        argv = [a for flag, text, _ in flags.values() for a in (flag, text)]
        opts = _imagination_options(build_parser().parse_args(command + argv))
        assert {name: getattr(opts, name) for name in flags} == {n: v for n, (_, _, v) in flags.items()}
