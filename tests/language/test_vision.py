from __future__ import annotations

import numpy as np
import pytest
import torch

from robot_nav.errors import CheckpointError, ConfigError
from robot_nav.language.data import PatchDataset, synthetic_dataset
from robot_nav.language.vision import (
    LanguageScorer,
    PatchEncoder,
    ReasonerWeightsMeta,
    VisionConfig,
    load_weights,
    patch_infonce,
    patch_labels,
    prepare_images,
    save_weights,
)
from robot_nav.language.vocab import PhraseBank, build_phrase_bank, phrases_for

SMALL = VisionConfig(image_size=64, width=24, blocks=1)


@pytest.mark.parametrize("size", [64, 128])
def test_encoder_shapes_and_unit_norm(size):
    torch.manual_seed(0)
    m = PatchEncoder(VisionConfig(width=24, blocks=1)).eval()
    with torch.no_grad():
        f = m(torch.rand(3, 3, size, size))
    assert f.shape == (3, 384, 16, 16)
    torch.testing.assert_close(f.norm(dim=1), torch.ones(3, 16, 16), atol=1e-4, rtol=0)


def test_prepare_images_accepts_uint8_hwc_and_rejects_bad():
    x = prepare_images(np.zeros((2, 40, 50, 3), np.uint8), 64)
    assert x.shape == (2, 3, 64, 64) and x.dtype == torch.float32
    with pytest.raises(ConfigError, match="NaN"):
        prepare_images(torch.full((1, 3, 64, 64), float("nan")), 64)
    with pytest.raises(ConfigError, match=r"\(B, 3, H, W\)"):
        prepare_images(torch.zeros(1, 4, 64, 64), 64)


def test_config_validation():
    with pytest.raises(ConfigError, match="image_size"):
        VisionConfig(image_size=100)
    with pytest.raises(ConfigError, match="init_temperature"):
        VisionConfig(init_temperature=0.0)


def test_patch_labels_majority_and_ignore():
    px = torch.full((1, 16, 16), -1, dtype=torch.long)
    px[0, :8, :8] = 2
    px[0, :8, 8:] = 1
    px[0, 8:, :8] = 1
    px[0, 8:12, :8] = 2  # 50/50 patch -> a label, whichever wins
    out = patch_labels(px, 2, 3)
    assert out[0, 0, 0] == 2 and out[0, 0, 1] == 1 and out[0, 1, 1] == -1


def test_infonce_ignores_unlabelled_and_accuracy():
    f = torch.nn.functional.normalize(torch.randn(1, 8, 2, 2), dim=1)
    bank = torch.nn.functional.normalize(torch.randn(3, 8), dim=1)
    labels = torch.full((1, 2, 2), -1)
    loss, acc = patch_infonce(f, labels, bank, torch.tensor(10.0))
    assert float(loss) == 0.0 and torch.isnan(acc)
    # features equal to their class embedding -> accuracy 1
    f2 = bank[[0, 1, 2, 0]].t().reshape(1, 8, 2, 2)
    loss2, acc2 = patch_infonce(f2, torch.tensor([[[0, 1], [2, 0]]]), bank, torch.tensor(50.0))
    assert float(acc2) == 1.0 and float(loss2) < 0.5


def _random_bank(names, seed=0):
    rng = np.random.default_rng(seed)
    e = rng.normal(size=(len(names), 2, 384)).astype(np.float32)
    e /= np.linalg.norm(e, axis=-1, keepdims=True)
    return PhraseBank(tuple(names), tuple((n, n) for n in names), e)


def test_contrastive_loss_decreases_on_synthetic_set():
    from robot_nav.language.train import TrainConfig, evaluate, fit

    ds = synthetic_dataset(24, size=32, grid=4, seed=1)
    ob, rb = _random_bank(ds.object_classes), _random_bank(ds.room_classes, 1)
    torch.manual_seed(0)
    m = PatchEncoder(VisionConfig(image_size=32, width=16, blocks=1))
    acc0, _, _ = evaluate(m, ds, ob, rb)
    cfg = TrainConfig(time_limit=600, max_steps=40, batch_size=8, threads=1)
    steps, _, losses, _ = fit(m, ds, ob, rb, cfg, log=lambda s: None)
    assert steps == 40
    assert np.mean(losses[-5:]) < 0.6 * np.mean(losses[:5])
    acc1, racc, n = evaluate(m, ds, ob, rb)
    assert n > 0 and acc1 > max(acc0, 0.7) and racc > 0.7
    assert m.scale().item() != pytest.approx(1 / 0.07)  # the temperature is learned


def test_weights_roundtrip_and_errors(tmp_path):
    torch.manual_seed(0)
    m = PatchEncoder(SMALL).eval()
    meta = ReasonerWeightsMeta(SMALL, ("bed", "wall"), ("kitchen",), "test")
    path = tmp_path / "w.safetensors"
    save_weights(m, meta, path, half=False)
    m2, meta2 = load_weights(path)
    assert meta2 == meta
    x = torch.rand(1, 3, 64, 64)
    with torch.no_grad():
        torch.testing.assert_close(m(x), m2(x))
    with pytest.raises(CheckpointError, match="not found"):
        load_weights(tmp_path / "missing.safetensors")
    bad = tmp_path / "bad.safetensors"
    bad.write_bytes(path.read_bytes()[:100])
    bad.with_suffix(".json").write_text(path.with_suffix(".json").read_text())
    with pytest.raises(CheckpointError, match="corrupt"):
        load_weights(bad)
    other = tmp_path / "other.safetensors"
    other.write_bytes(path.read_bytes())
    other.with_suffix(".json").write_text(
        path.with_suffix(".json").read_text().replace('"width": 24', '"width": 32')
    )
    with pytest.raises(CheckpointError, match="do not match"):
        load_weights(other)
    broken = tmp_path / "broken.safetensors"
    broken.write_bytes(path.read_bytes())
    broken.with_suffix(".json").write_text("{not json")
    with pytest.raises(CheckpointError, match="malformed"):
        load_weights(broken)


class _FixedFeatures(PatchEncoder):
    """Encoder whose features are chosen by the test (left half = one text embedding, right = another)."""

    def __init__(self, left: np.ndarray, right: np.ndarray) -> None:
        super().__init__(SMALL)
        self._l, self._r = torch.from_numpy(left), torch.from_numpy(right)

    def forward(self, images):
        b = images.shape[0]
        f = torch.zeros(b, 384, 8, 8)
        f[:, :, :, :4] = self._l[None, :, None, None]
        f[:, :, :, 4:] = self._r[None, :, None, None]
        return f


def test_scorer_alignment_goal_highest_where_goal_is(hash_encoder):
    goal, other = hash_encoder.encode(["fridge", "sofa"])
    model = _FixedFeatures(other, goal)
    meta = ReasonerWeightsMeta(SMALL, ("bed", "wall"), ("kitchen",))
    scorer = LanguageScorer(model, meta, hash_encoder)
    a = scorer.align(torch.rand(2, 3, 64, 64), "walk past the sofa and stop by the fridge")
    assert a.s.shape == (2, 64, 64) and a.goal.shape == (2, 64, 64)
    assert a.goal[:, :, 40:].mean() > 0.9 and a.goal[:, :, :24].mean() < 0.1
    assert a.s[:, :, 40:].mean() > a.s[:, :, :24].mean()  # goal weighs more than the other landmark
    assert 0 <= a.s.min() and a.s.max() <= 1
    fs = scorer.frame_scores(np.zeros((3, 128, 128, 3), np.uint8), "stop by the fridge")
    assert fs.shape == (3,) and np.all((fs >= 0) & (fs <= 1))
    # an instruction without the goal in view scores lower
    low = scorer.frame_scores(torch.rand(1, 3, 64, 64), "stop by the bathtub")
    high = scorer.frame_scores(torch.rand(1, 3, 64, 64), "stop by the fridge")
    assert high[0] > low[0]


def test_phrase_bank_with_real_encoder(minilm):
    assert phrases_for("wine_rack")[0] == "a wine rack"
    bank = build_phrase_bank(("bed", "sofa", "wine_rack"), minilm)
    assert bank.embeddings.shape[:2] == (3, max(len(phrases_for(n)) for n in ("bed", "sofa", "wine_rack")))
    np.testing.assert_allclose(np.linalg.norm(bank.prototypes, axis=1), 1.0, atol=1e-5)


def test_goal_margin_is_calibrated_against_the_best_rival(hash_encoder):
    goal, other = hash_encoder.encode(["fridge", "sofa"])
    meta = ReasonerWeightsMeta(SMALL, ("bed", "wall"), ("kitchen",))
    a = LanguageScorer(_FixedFeatures(other, goal), meta, hash_encoder).align(
        torch.rand(1, 3, 64, 64), "walk past the sofa and stop by the fridge"
    )
    assert a.goal_margin is not None and a.goal_margin.shape == (1, 64, 64)
    assert a.goal_margin_patch is not None and a.goal_margin_patch.shape == (1, 8, 8)
    assert 0.0 <= a.goal_margin.min() and a.goal_margin.max() <= 1.0
    # where the goal phrase wins the margin is > 0.5, where another phrase wins it is < 0.5, and the
    # margin never exceeds the winner-take-all ratio r_goal (which is 1 for any win, however narrow)
    assert a.goal_margin_patch[0, :, 4:].min() > 0.5 and a.goal_margin_patch[0, :, :4].max() < 0.5
    assert np.all(a.goal_margin_patch <= a.goal_patch + 1e-6)


def test_color_rivals_swap_the_colour_word_only():
    from robot_nav.language.vision import color_rivals

    assert color_rivals("blue rug", ("red", "blue", "green")) == ["red rug", "green rug"]
    assert color_rivals("the rug", ("red", "blue")) == []
    assert color_rivals("blue rug", ()) == []
    assert color_rivals("big red sofa", ("red", "pink")) == ["big pink sofa"]


def test_colour_trained_weights_ground_a_coloured_goal_against_its_other_colours(hash_encoder):
    """The patch on the left shows a green rug, the right one the blue rug the instruction names: with
    colour-trained weights the green rug loses to its own phrase (a rival); without, nothing says so."""
    green, blue = hash_encoder.encode(["green rug", "blue rug"])
    plain = ReasonerWeightsMeta(SMALL, ("rug", "wall"), ("kitchen",))
    colored = ReasonerWeightsMeta(SMALL, ("rug", "wall"), ("kitchen",), "", ("green", "blue", "red"))
    text = "walk into the kitchen and stop by the blue rug"
    x = torch.rand(1, 3, 64, 64)
    a0 = LanguageScorer(_FixedFeatures(green, blue), plain, hash_encoder).align(x, text)
    a1 = LanguageScorer(_FixedFeatures(green, blue), colored, hash_encoder).align(x, text)
    q = LanguageScorer(_FixedFeatures(green, blue), colored, hash_encoder).query(text)
    assert "green rug" in q.phrases and "red rug" in q.phrases and q.phrases[0] == "blue rug"
    assert a1.goal_margin_patch[0, :, :4].max() < 0.2  # the green rug: its own phrase wins
    assert a0.goal_margin_patch[0, :, :4].min() > a1.goal_margin_patch[0, :, :4].max()
    assert a1.goal_margin_patch[0, :, 4:].min() > 0.5  # the blue rug still grounds the goal


def test_colour_term_learns_colour_given_the_class_and_leaves_a_colour_free_run_unchanged():
    from robot_nav.language.train import TrainConfig, color_targets, evaluate_color, fit
    from robot_nav.language.vocab import COLOR_WORDS

    ds = synthetic_dataset(32, size=32, grid=4, seed=2, colors=3)
    ob, rb = _random_bank(ds.object_classes), _random_bank(ds.room_classes, 1)
    n = len(ds.object_classes) * len(COLOR_WORDS)
    rng = np.random.default_rng(3)
    e = rng.normal(size=(n, 2, 384)).astype(np.float32)
    cb = PhraseBank(
        tuple(f"c{i}" for i in range(n)),
        tuple(("a", "b") for _ in range(n)),
        e / np.linalg.norm(e, axis=-1, keepdims=True),
    )
    t = color_targets(ds)
    assert np.all((t >= 0) == (ds.color_labels >= 0) & (ds.object_labels >= 0))
    assert np.all(t[t >= 0] % len(COLOR_WORDS) == ds.color_labels[t >= 0])

    def run(data, cfg, bank=None):
        torch.manual_seed(0)
        m = PatchEncoder(VisionConfig(image_size=32, width=16, blocks=1))
        return m, fit(m, data, ob, rb, cfg, log=lambda s: None, color_bank=bank)[2]

    base = TrainConfig(time_limit=600, max_steps=12, batch_size=8, threads=1)
    no_color = PatchDataset(ds.images, ds.object_labels, ds.room_labels, ds.object_classes, ds.room_classes)
    _, l_without = run(no_color, base)
    _, l_with_labels = run(ds, base)
    assert l_without == l_with_labels  # color_weight 0: same random stream, same run
    m0 = PatchEncoder(VisionConfig(image_size=32, width=16, blocks=1))
    acc0, n0 = evaluate_color(m0, ds, cb)
    m, _ = run(ds, TrainConfig(time_limit=600, max_steps=80, batch_size=8, threads=1, color_weight=1.0), cb)
    acc, n1 = evaluate_color(m, ds, cb)
    assert n0 == n1 > 0 and acc > max(acc0, 0.6)  # chance among 11 colour words ~0.09
    with pytest.raises(ConfigError, match="colour bank"):
        fit(m, ds, ob, rb, TrainConfig(max_steps=1, color_weight=1.0), log=lambda s: None)
    with pytest.raises(ConfigError, match="color_weight"):
        TrainConfig(color_weight=-1.0)
