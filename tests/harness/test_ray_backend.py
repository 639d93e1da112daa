"""`--backend ray` for `robot-nav eval` and `robot-nav collect`, against a local Ray instance
(`ray.init(num_cpus=2, include_dashboard=False)`); skipped when Ray is not installed (optional extra).

    python -m pytest tests/harness/test_ray_backend.py -q              # the missing-Ray message only
    python -m pytest tests/harness/test_ray_backend.py -q -m slow      # the Ray runs (~1 min)
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np
import pytest

from robot_nav.errors import ConfigError
from robot_nav.harness.evaluate import RESULTS_FILE, SUMMARY_FILE, EvalConfig, run_eval

STEPS = 4  # [decisions] per episode


@pytest.fixture(scope="module")
def ray_local():
    ray = pytest.importorskip("ray")
    if not ray.is_initialized():
        ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    yield ray
    ray.shutdown()


def _episodes():
    from robot_nav.scenes.registry import list_scenes, load_named_spec
    from robot_nav.tasks.generate import GenerationConfig, generate_scene_episodes

    scenes = sorted(
        (s for s in list_scenes("val_unseen") if s.source == "procedural"), key=lambda s: s.area_m2
    )
    gen = GenerationConfig(episodes_per_scene=2, objectnav_per_scene=1)
    return tuple(generate_scene_episodes(load_named_spec(scenes[0].name), "val_unseen", gen))


def _cfg(out: Path, eps, **kw) -> EvalConfig:
    base = dict(
        split="val_unseen",
        variants=("frontier",),
        episodes=len(eps),
        out_dir=out,
        workers=0,
        max_steps=STEPS,
        progress=False,
        grounding=False,
        episode_list=eps,
    )
    base.update(kw)
    return EvalConfig(**base)


def _by_key(out: Path) -> dict:
    drop = {"step_times", "latency", "wall_time_s", "notes"}
    recs = [json.loads(x) for x in (out / RESULTS_FILE).read_text().splitlines()]
    keys = [(r["episode_id"], r["variant"]) for r in recs]
    assert len(keys) == len(set(keys))
    return {(r["episode_id"], r["variant"]): {k: v for k, v in r.items() if k not in drop} for r in recs}


def test_missing_ray_is_a_clear_config_error(tmp_path: Path, monkeypatch) -> None:
    monkeypatch.setitem(sys.modules, "ray", None)  # import ray -> ImportError
    from robot_nav.harness.evaluate import import_ray
    from robot_nav.imagination.collect import CollectConfig, run_collect

    with pytest.raises(ConfigError, match=r"robot_nav\[ray\]"):
        import_ray()
    with pytest.raises(ConfigError, match=r"robot_nav\[ray\]"):
        run_collect(
            CollectConfig(out=str(tmp_path / "c"), frames=20, chunks=1, backend="ray", scenes=("test_room",))
        )
    with pytest.raises(ConfigError, match="backend"):
        EvalConfig(backend="spark")
    with pytest.raises(ConfigError, match="chunks"):
        CollectConfig(chunks=0)


@pytest.mark.slow
def test_eval_on_ray_matches_the_local_run(tmp_path: Path, ray_local) -> None:
    eps = _episodes()
    res = run_eval(_cfg(tmp_path / "ray", eps, backend="ray", workers=2))
    assert (res.n_pairs, res.n_run, res.n_failed) == (3, 3, 0)
    run_eval(_cfg(tmp_path / "local", eps, workers=0))
    ray_recs, local_recs = _by_key(tmp_path / "ray"), _by_key(tmp_path / "local")
    assert set(ray_recs) == set(local_recs)
    for k, a in ray_recs.items():
        b = local_recs[k]
        assert a["status"] == "ok" and a["seed"] == b["seed"]
        assert {x: v for x, v in a.items() if x not in ("metrics", "code_sha")} == {
            x: v for x, v in b.items() if x not in ("metrics", "code_sha")
        }
        num = {x: v for x, v in a["metrics"].items() if isinstance(v, float)}
        # another process (one torch/OpenMP thread): geodesics may differ in the last bits (~1e-12 m)
        assert {x: b["metrics"][x] for x in num} == pytest.approx(num, rel=1e-9, abs=1e-9)
    summary = json.loads((tmp_path / "ray" / SUMMARY_FILE).read_text())
    assert summary["config"]["backend"] == "ray"
    # resume on Ray: nothing left to run
    res2 = run_eval(_cfg(tmp_path / "ray", eps, backend="ray", workers=2))
    assert (res2.n_run, res2.n_skipped) == (0, 3)


@pytest.mark.slow
def test_collect_chunks_on_ray_equal_local_chunks_and_merge(tmp_path: Path, ray_local) -> None:
    pytest.importorskip("robot_nav.sim")
    from robot_nav.imagination.collect import CollectConfig, chunk_configs, run_collect
    from robot_nav.imagination.data import WindowDataset, load_manifest, load_shard
    from robot_nav.scenes.registry import list_scenes

    small = sorted((s for s in list_scenes("train") if s.source == "procedural"), key=lambda s: s.area_m2)
    scenes = tuple(s.name for s in small[:2])
    kw = dict(frames=40, resolution=16, traj_frames=(10, 14), frames_per_shard=16, scenes=scenes, chunks=2)
    chunks = chunk_configs(CollectConfig(out=str(tmp_path / "x"), **kw))
    assert [c.scenes for c in chunks] == [(scenes[0],), (scenes[1],)]  # disjoint
    assert sum(c.frames for c in chunks) == 40 and chunks[0].seed != chunks[1].seed

    ray_man = run_collect(CollectConfig(out=str(tmp_path / "ray"), backend="ray", **kw))
    loc_man = run_collect(CollectConfig(out=str(tmp_path / "loc"), backend="local", **kw))
    assert ray_man.frames == loc_man.frames >= 40
    assert set(ray_man.scenes) == set(scenes)
    names = [s.file for s in ray_man.shards]
    assert len(set(Path(n).stem for n in names)) == len(names)  # distinct prefixes: no stem collides
    assert {n.split("_")[1] for n in names} == {"c000", "c001"}
    assert sorted(p.name for p in (tmp_path / "ray").iterdir()) == sorted([*names, "manifest.json"])
    assert load_manifest(tmp_path / "ray") == ray_man
    assert ray_man.action_stats.count == ray_man.frames - sum(len(s.traj_lengths) for s in ray_man.shards)
    for a, b in zip(ray_man.shards, loc_man.shards, strict=True):  # same data whichever backend ran it
        assert a == b
        sa, sb = load_shard(tmp_path / "ray" / a.file), load_shard(tmp_path / "loc" / b.file)
        np.testing.assert_array_equal(sa.rgb, sb.rgb)
        np.testing.assert_array_equal(sa.poses, sb.poses)
    assert ray_man.action_stats == loc_man.action_stats
    # the pooled statistics are those of all stored actions (pad rows after each trajectory excluded)
    acts = []
    for info in ray_man.shards:
        sh = load_shard(tmp_path / "ray" / info.file)
        st = sh.traj_start
        acts += [sh.actions[st[i] : st[i + 1] - 1] for i in range(len(st) - 1)]
    a = np.concatenate(acts).astype(np.float64)
    st = ray_man.action_stats
    assert st.count == len(a)
    np.testing.assert_allclose(st.mean, a.mean(0), rtol=1e-5, atol=1e-7)
    np.testing.assert_allclose(st.std, a.std(0), rtol=1e-4, atol=1e-6)
    np.testing.assert_allclose(st.abs_mean, np.abs(a).mean(0), rtol=1e-5, atol=1e-7)
    assert next(iter(WindowDataset(tmp_path / "ray", 4, 2))).frames.shape[1:] == (4, 16, 16)


@pytest.mark.slow
def test_eval_on_ray_runs_lockstep_batches_with_the_local_records(tmp_path: Path, ray_local) -> None:
    eps = _episodes()
    res = run_eval(_cfg(tmp_path / "ray", eps, backend="ray", workers=2, batch=2))  # tasks of 2 and 1 pairs
    assert (res.n_pairs, res.n_run, res.n_failed) == (3, 3, 0)
    run_eval(_cfg(tmp_path / "local", eps, workers=0))
    ray_recs, local_recs = _by_key(tmp_path / "ray"), _by_key(tmp_path / "local")
    assert set(ray_recs) == set(local_recs)
    for k, a in ray_recs.items():
        b = local_recs[k]
        assert a["steps"] == b["steps"] and a["stop_reason"] == b["stop_reason"]
        num = {x: v for x, v in a["metrics"].items() if isinstance(v, float)}
        assert {x: b["metrics"][x] for x in num} == pytest.approx(num, rel=1e-9, abs=1e-9)
