"""The shipped weights load and drive the reasoner on a real simulator observation."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from robot_nav.language.vision import LanguageScorer, default_weights_path


@pytest.fixture(scope="module")
def scorer(minilm):
    if not default_weights_path().is_file():
        pytest.skip("shipped language weights not present")
    return LanguageScorer.from_weights(text_encoder=minilm)


def test_frame_scores_accept_64_and_128_batches(scorer):
    for size in (64, 128):
        fs = scorer.frame_scores(torch.rand(3, 3, size, size), "walk past the sofa and stop by the bed")
        assert fs.shape == (3,) and np.all(np.isfinite(fs)) and np.all((fs >= 0) & (fs <= 1))


def test_reasoner_on_a_sim_observation(scorer):
    pytest.importorskip("pybullet")
    from robot_nav.agent.interfaces import Reasoner
    from robot_nav.language.prior import LanguageReasoner
    from robot_nav.mapping.mapper import Mapper
    from robot_nav.robot.spec import load_robot_spec
    from robot_nav.scenes.test_room import build_test_room
    from robot_nav.sim.sim_robot import SimRobot

    reasoner = LanguageReasoner(scorer)
    assert isinstance(reasoner, Reasoner)
    robot = SimRobot(load_robot_spec(), build_test_room())
    mapper = Mapper()
    text = "walk past the table and stop next to the bed"
    try:
        obs = robot.reset()
        state = mapper.update(obs)
        reasoner.reset(text)
        v = reasoner.prior(text, obs, state)
        sig = reasoner.goal_confidence(text, obs, state)
    finally:
        robot.close()
    assert v.shape == state.shape and v.dtype == np.float32
    assert np.all((v >= 0) & (v <= 1)) and v.max() > 0
    assert 0.0 <= sig.confidence <= 1.0
    assert reasoner.last is not None and reasoner.last.confidence.max() > 0
