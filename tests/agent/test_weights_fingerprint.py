"""Run results name the weights they came from, imagination variants included.

python -m pytest tests/agent/test_weights_fingerprint.py -q
"""

from __future__ import annotations

import hashlib

import pytest

from robot_nav.agent.runner import load_component, weights_fingerprint


def _sha(path) -> str:
    return hashlib.sha256(open(path, "rb").read()).hexdigest()[:12]


@pytest.mark.parametrize("variant", ["vista", "vistav2"])
def test_imagination_variants_fingerprint_world_model_and_head(variant: str) -> None:
    try:
        term = load_component("imagination", variant)
    except Exception as exc:  # the shipped weights are part of the repo: say why they do not load
        pytest.fail(f"imagination term for {variant} does not load: {exc}")
    fp = weights_fingerprint(None, variant)
    assert fp["world_model"] == _sha(term.config.weights_path())
    if variant == "vistav2":
        assert fp["i2v_head"] == _sha(term.config.head_path())
    else:
        assert "i2v_head" not in fp  # vista does not use the head
    assert "world_model" not in weights_fingerprint(None, "vlfm")  # no imagination, no world-model weights


def test_gate_theta_gives_vistav2_its_own_term_and_the_others_ignore_it() -> None:
    from robot_nav.agent.runner import RunConfig
    from robot_nav.errors import ConfigError

    default = load_component("imagination", "vistav2")
    swept = load_component("imagination", "vistav2", gate_theta=0.3)
    assert swept is not default and swept is load_component("imagination", "vistav2", gate_theta=0.3)
    assert swept.config.fusion.theta == 0.3 and default.config.fusion.theta == 0.6
    assert load_component("imagination", "vista", gate_theta=0.3) is load_component("imagination", "vista")
    with pytest.raises(ConfigError, match=r"--gate-theta.*1\.2"):
        RunConfig(gate_theta=1.2)
