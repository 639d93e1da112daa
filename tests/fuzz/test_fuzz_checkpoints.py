"""Fuzz model checkpoints: truncated, bit-flipped, wrong shapes, wrong kinds, pickle bombs and malicious
`__reduce__` payloads -> CheckpointError (torch weights_only / safetensors refuse code), never a traceback."""

from __future__ import annotations

import json
import os
import pickle
import shutil

import pytest
import torch
from fuzz_count import tried
from hypothesis import given
from hypothesis import strategies as st

from robot_nav.errors import CheckpointError
from robot_nav.imagination.checkpoint import config_json, load_checkpoint, load_vae, save_checkpoint
from robot_nav.imagination.vae import VAE, VAEConfig

MARKER = "robot_nav_fuzz_pwned"


class Evil:
    """Unpickling this runs a shell command (what a weights_only loader must refuse)."""

    def __init__(self, marker: str) -> None:
        self.marker = marker

    def __reduce__(self):
        return (os.system, (f"touch {self.marker}",))


@pytest.fixture(scope="module")
def vae_ckpt(tmp_path_factory):
    cfg = VAEConfig(base_channels=8, downsample=1)
    torch.manual_seed(0)
    path = tmp_path_factory.mktemp("ck") / "vae.pt"
    save_checkpoint(
        path, {"kind": "vae", "step": 3, "model_config": config_json(cfg), "model": VAE(cfg).state_dict()}
    )
    return path


def test_valid_checkpoint_loads(vae_ckpt):
    tried("checkpoint")
    assert isinstance(load_vae(vae_ckpt), VAE)


@given(st.floats(0.0, 0.999))
def test_truncated_checkpoint(tmp_path_factory, vae_ckpt, frac):
    tried("checkpoint")
    raw = vae_ckpt.read_bytes()
    path = tmp_path_factory.mktemp("ck") / "t.pt"
    path.write_bytes(raw[: int(frac * len(raw))])
    with pytest.raises(CheckpointError):
        load_vae(path)


@given(st.lists(st.tuples(st.floats(0, 1, exclude_max=True), st.integers(0, 255)), min_size=1, max_size=8))
def test_bit_flipped_checkpoint_loads_or_is_refused(tmp_path_factory, vae_ckpt, flips):
    tried("checkpoint")
    raw = bytearray(vae_ckpt.read_bytes())
    for where, value in flips:
        raw[int(where * len(raw))] = value
    path = tmp_path_factory.mktemp("ck") / "f.pt"
    path.write_bytes(bytes(raw))
    try:
        load_vae(path)  # a flip inside tensor data is still a loadable file
    except CheckpointError:
        pass


def _payload(**changes):
    cfg = VAEConfig(base_channels=8, downsample=1)
    d = {"kind": "vae", "step": 0, "model_config": config_json(cfg), "model": VAE(cfg).state_dict()}
    d.update(changes)
    return d


@pytest.mark.parametrize(
    "name, change",
    [
        ("wrong shape", lambda d: d["model"].update({k: torch.zeros(3, 3) for k in list(d["model"])[:1]})),
        ("missing tensor", lambda d: d["model"].pop(next(iter(d["model"])))),
        ("extra tensor", lambda d: d["model"].update({"bogus.weight": torch.zeros(1)})),
        ("wrong kind", lambda d: d.update(kind="student")),
        ("no model", lambda d: d.pop("model")),
        ("bad config json", lambda d: d.update(model_config="{not json")),
        ("config of another shape", lambda d: d.update(model_config=json.dumps({"base_channels": 16}))),
        ("unknown config field", lambda d: d.update(model_config=json.dumps({"bogus": 1}))),
        ("invalid config value", lambda d: d.update(model_config=json.dumps({"downsample": 9}))),
        (
            "NaN weights",
            lambda d: d["model"].update({k: v * float("nan") for k, v in list(d["model"].items())[:1]}),
        ),
    ],
)
def test_malformed_checkpoints(tmp_path, name, change):
    tried("checkpoint")
    d = _payload()
    change(d)
    path = tmp_path / "m.pt"
    save_checkpoint(path, d)
    with pytest.raises(CheckpointError):  # NaN weights too: a model that can only output NaN is refused
        load_vae(path)


def test_malicious_reduce_is_refused(tmp_path, monkeypatch):
    """A torch.save'd payload with a __reduce__ that runs a command: refused, and the command never ran."""
    monkeypatch.chdir(tmp_path)
    tried("checkpoint", 3)
    path = tmp_path / "evil.pt"
    torch.save({"format": 1, "kind": "vae", "step": 0, "model_config": "{}", "model": Evil(MARKER)}, path)
    with pytest.raises(CheckpointError, match="weights-only"):
        load_checkpoint(path)
    legacy = tmp_path / "evil_legacy.pt"
    torch.save({"model": Evil(MARKER)}, legacy, _use_new_zipfile_serialization=False)
    with pytest.raises(CheckpointError):
        load_vae(legacy)
    raw = tmp_path / "evil.pkl"
    raw.write_bytes(pickle.dumps(Evil(MARKER)))
    with pytest.raises(CheckpointError):
        load_vae(raw)
    assert not (tmp_path / MARKER).exists()


def test_pickle_bombs_are_refused_quickly(tmp_path):
    """A nested-reference 'billion laughs' list (2^40 logical items, a few bytes on disk) and a pickle that
    asks for a 1 TB bytearray: neither expands; both end in CheckpointError."""
    tried("checkpoint", 2)
    x: list = []
    for _ in range(40):
        x = [x, x]
    laughs = tmp_path / "laughs.pt"
    torch.save(x, laughs)
    with pytest.raises(CheckpointError, match="not a robot_nav checkpoint"):
        load_vae(laughs)

    class Huge:
        def __reduce__(self):
            return (bytearray, (10**12,))

    huge = tmp_path / "huge.pt"
    huge.write_bytes(pickle.dumps(Huge()))
    with pytest.raises(CheckpointError):
        load_vae(huge)


def test_missing_and_directory(tmp_path):
    tried("checkpoint", 2)
    with pytest.raises(CheckpointError, match="does not exist"):
        load_vae(tmp_path / "nope.pt")
    with pytest.raises(CheckpointError):
        load_vae(tmp_path)


# ------------------------------------------------------------------------------------------------ safetensors
@pytest.fixture(scope="module")
def language_weights():
    from robot_nav.language.vision import default_weights_path

    path = default_weights_path()
    if not path.is_file() or not path.with_suffix(".json").is_file():
        pytest.skip(f"no shipped language weights at {path}")
    return path


def _copy_weights(src, dst_dir, raw: bytes | None = None):
    dst = dst_dir / "w.safetensors"
    shutil.copy(src.with_suffix(".json"), dst.with_suffix(".json"))
    dst.write_bytes(src.read_bytes() if raw is None else raw)
    return dst


@given(st.floats(0.0, 0.999))
def test_truncated_safetensors(tmp_path_factory, language_weights, frac):
    from robot_nav.language.vision import load_weights

    tried("checkpoint")
    raw = language_weights.read_bytes()
    path = _copy_weights(language_weights, tmp_path_factory.mktemp("st"), raw[: int(frac * len(raw))])
    with pytest.raises(CheckpointError):
        load_weights(path)


def test_safetensors_header_lies_and_wrong_shapes(tmp_path, language_weights):
    from safetensors.torch import load_file, save_file

    from robot_nav.language.vision import load_weights

    tried("checkpoint", 3)
    raw = language_weights.read_bytes()
    # a header that claims 2^62 bytes of JSON
    path = _copy_weights(language_weights, tmp_path, (2**62).to_bytes(8, "little") + raw[8:])
    with pytest.raises(CheckpointError):
        load_weights(path)
    sd = load_file(str(language_weights))
    key = next(k for k, v in sd.items() if v.ndim >= 2)
    sd[key] = torch.zeros(1, 2, 3)
    bad = tmp_path / "shape"
    bad.mkdir()
    path = _copy_weights(language_weights, bad)
    save_file(sd, str(path))
    with pytest.raises(CheckpointError, match="do not match"):
        load_weights(path)
    path.with_suffix(".json").write_text('{"vision": {"width": "wide"}}')
    with pytest.raises(CheckpointError):
        load_weights(path)


def test_checkpoint_config_the_model_cannot_build(tmp_path):
    tried("checkpoint")
    path = tmp_path / "c.pt"
    save_checkpoint(path, _payload(model_config=json.dumps({"base_channels": 12})))
    with pytest.raises(CheckpointError):
        load_vae(path)
