"""`robot-nav eval`: JSONL + summary + table, resume after a torn write, recorded failures, seeds that do not
depend on the worker count.

    python -m pytest tests/harness/test_eval.py -q            # fast ones
    python -m pytest tests/harness/test_eval.py -q -m slow    # worker-count independence (process pools)
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import pytest

from robot_nav.errors import ConfigError
from robot_nav.harness.evaluate import (
    RESULTS_FILE,
    SUMMARY_FILE,
    TABLE_FILE,
    EvalConfig,
    ResultWriter,
    markdown_table,
    plan_eval,
    read_results,
    run_eval,
    select_episodes,
    selected_episodes,
    summarize,
)
from robot_nav.tasks.splits import split_episodes as load_split_episodes

STEPS = 3  # [decisions] per episode: enough to exercise the loop, fast


def fresh_episodes(n_r2r: int = 2, n_obj: int = 1):
    """Episodes generated now on the smallest procedural val_unseen scene (no ../shared needed, and never
    stale when the procedural generator changes before the committed splits are regenerated)."""
    from robot_nav.scenes.registry import list_scenes, load_named_spec
    from robot_nav.tasks.generate import GenerationConfig, generate_scene_episodes

    scenes = sorted(
        (s for s in list_scenes("val_unseen") if s.source == "procedural"), key=lambda s: s.area_m2
    )
    cfg = GenerationConfig(episodes_per_scene=n_r2r, objectnav_per_scene=n_obj)
    eps = generate_scene_episodes(load_named_spec(scenes[0].name), "val_unseen", cfg)
    assert sum(e.task == "r2r" for e in eps) == n_r2r and sum(e.task == "objectnav" for e in eps) == n_obj
    return tuple(eps)


@pytest.fixture(scope="module")
def episodes():
    """Two R2R-style and one object-goal episode."""
    return fresh_episodes()


def _cfg(out: Path, episodes, **kw) -> EvalConfig:
    base = dict(
        split="val_unseen",
        variants=("frontier",),
        episodes=len(episodes),
        out_dir=out,
        workers=0,
        max_steps=STEPS,
        progress=False,
        grounding=False,  # frontier without the language model: fast (loading it costs 10-40 s here)
        episode_list=tuple(episodes),
    )
    base.update(kw)
    return EvalConfig(**base)


def _lines(out: Path) -> list[dict]:
    return [json.loads(x) for x in (out / RESULTS_FILE).read_text().splitlines()]


def _strict(text: str) -> object:
    """`json.loads` that refuses the non-JSON tokens NaN / Infinity / -Infinity."""

    def refuse(token: str) -> None:
        raise ValueError(f"not strict JSON: {token}")

    return json.loads(text, parse_constant=refuse)


def _strip(rec: dict) -> dict:
    """A record without its timing fields (those differ run to run)."""
    drop = {"step_times", "latency", "wall_time_s", "notes"}
    return {k: v for k, v in rec.items() if k not in drop}


def test_eval_writes_jsonl_summary_table_and_resumes_after_torn_write(tmp_path: Path, episodes) -> None:
    out = tmp_path / "ev"
    res = run_eval(_cfg(out, episodes))
    assert (res.n_pairs, res.n_run, res.n_skipped, res.n_failed) == (3, 3, 0, 0)
    recs = _lines(out)
    assert len(recs) == 3 and {r["status"] for r in recs} == {"ok"}
    assert all(r["metrics"]["steps"] == STEPS and len(r["step_times"]) == STEPS for r in recs)
    summary = json.loads((out / SUMMARY_FILE).read_text())
    assert set(summary["tasks"]) == {"r2r", "objectnav"}  # tasks reported separately
    r2r = summary["tasks"]["r2r"]["variants"]["frontier"]
    assert r2r["n_ok"] == 2 and r2r["n_failed"] == 0
    for name in ("success", "spl", "ne", "tl", "osr", "ndtw", "sdtw", "success_1m", "collisions"):
        stat = r2r["metrics"][name]
        assert stat["ci_low"] <= stat["mean"] <= stat["ci_high"], name
    assert r2r["step_latency_s"]["n"] == 2 * STEPS and r2r["step_latency_s"]["median"] > 0
    assert summary["config"]["episode_ids"] == [e.episode_id for e in episodes]
    table = (out / TABLE_FILE).read_text()
    assert "## r2r" in table and "## objectnav" in table and "| frontier | 2 |" in table

    # kill simulation: the process died while writing the last line
    path = out / RESULTS_FILE
    raw = path.read_bytes()
    cut = raw.rstrip(b"\n").rfind(b"\n") + 1 + 25  # 25 bytes into the last record
    path.write_bytes(raw[:cut])
    assert len(read_results(path)) == 2  # the torn line is ignored on read
    res2 = run_eval(_cfg(out, episodes))
    assert (res2.n_run, res2.n_skipped) == (1, 2)
    recs2 = _lines(out)  # every line parses, no duplicates
    assert len(recs2) == 3 and len({(r["episode_id"], r["variant"]) for r in recs2}) == 3
    assert [_strip(r) for r in recs2] == [_strip(r) for r in recs]  # rerun reproduces the lost episode

    # a third run has nothing left to do; --summary-only never runs anything
    res3 = run_eval(_cfg(out, episodes))
    assert (res3.n_run, res3.n_skipped) == (0, 3)
    res4 = run_eval(_cfg(out, episodes[:2], summary_only=True))
    assert res4.n_run == 0 and set(res4.summary["tasks"]) == {"r2r"}
    # a different result-changing config in the same directory is refused
    with pytest.raises(ConfigError, match="max_steps"):
        run_eval(_cfg(out, episodes, max_steps=STEPS + 1))


def test_failing_episode_is_recorded_and_the_run_goes_on(tmp_path: Path, episodes) -> None:
    bogus = dataclasses.replace(episodes[0], episode_id="bogus_episode", scene_id="no_such_scene")
    eps = (bogus, episodes[1])
    out = tmp_path / "ev"
    res = run_eval(_cfg(out, eps))
    assert res.n_failed == 1 and res.n_run == 2
    by_id = {r["episode_id"]: r for r in _lines(out)}
    err = by_id["bogus_episode"]
    assert err["status"] == "error" and err["error"]["type"] == "SceneError"
    assert "no_such_scene" in err["error"]["message"]
    assert by_id[episodes[1].episode_id]["status"] == "ok"
    summary = json.loads((out / SUMMARY_FILE).read_text())
    block = summary["tasks"]["r2r"]["variants"]["frontier"]
    assert block["n_failed"] == 1 and block["n_ok"] == 1 and "SceneError" in block["errors"][0]
    # a rerun skips the recorded failure; --retry-failed runs it again (and it fails again)
    assert run_eval(_cfg(out, eps)).n_run == 0
    assert run_eval(_cfg(out, eps, retry_failed=True)).n_run == 1
    assert len(_lines(out)) == 3 and run_eval(_cfg(out, eps)).n_failed == 1  # the retry superseded it


def test_select_episodes_is_deterministic_and_task_balanced() -> None:
    eps = load_split_episodes("val_unseen")
    a = select_episodes(eps, 14)
    assert a == select_episodes(eps, 14) and len(a) == 14
    tasks = [e.task for e in a]
    share = sum(e.task == "objectnav" for e in eps) / len(eps)
    assert tasks.count("objectnav") == round(14 * share)
    assert len({e.scene_id for e in a if e.task == "r2r"}) == tasks.count("r2r")  # one per scene first
    assert all(e.task == "objectnav" for e in select_episodes(eps, 5, task="objectnav"))


@pytest.mark.slow
def test_results_do_not_depend_on_worker_count(tmp_path: Path, episodes) -> None:
    eps = episodes[:2]
    kw = dict(variants=("frontier",), max_steps=8)
    run_eval(_cfg(tmp_path / "w1", eps, workers=1, **kw))
    run_eval(_cfg(tmp_path / "w2", eps, workers=2, **kw))
    run_eval(_cfg(tmp_path / "w0", eps, workers=0, **kw))
    key = lambda r: (r["episode_id"], r["variant"])  # noqa: E731
    one = sorted((_strip(r) for r in _lines(tmp_path / "w1")), key=key)
    two = sorted((_strip(r) for r in _lines(tmp_path / "w2")), key=key)
    zero = sorted((_strip(r) for r in _lines(tmp_path / "w0")), key=key)
    assert one == two  # bit-identical across worker counts (each worker: one torch/OpenMP thread)
    # in this process (other thread settings) geodesics may differ in the last bits (~1e-12 m)
    assert len(zero) == len(one)
    for a, b in zip(one, zero, strict=True):
        assert {k: v for k, v in a.items() if k != "metrics"} == {
            k: v for k, v in b.items() if k != "metrics"
        }
        num = {k: v for k, v in a["metrics"].items() if isinstance(v, float)}
        assert {k: b["metrics"][k] for k in num} == pytest.approx(num, rel=1e-9, abs=1e-9)
        assert {k: v for k, v in a["metrics"].items() if k not in num} == {
            k: v for k, v in b["metrics"].items() if k not in num
        }
    assert all(r["status"] == "ok" for r in one)


def test_regenerated_episode_is_run_again(tmp_path: Path, episodes) -> None:
    out = tmp_path / "ev"
    ep = episodes[0]
    assert run_eval(_cfg(out, (ep,))).n_run == 1
    assert run_eval(_cfg(out, (ep,))).n_run == 0
    # the split was regenerated: same id, other instruction -> the old record no longer counts
    changed = dataclasses.replace(ep, instruction=dataclasses.replace(ep.instruction, instruction_text="go"))
    res = run_eval(_cfg(out, (changed,)))
    assert res.n_run == 1 and res.summary["tasks"]["r2r"]["variants"]["frontier"]["n_episodes"] == 1
    recs = _lines(out)
    assert len(recs) == 2 and recs[0]["episode_sha"] != recs[1]["episode_sha"]
    assert res.summary["code_sha"] == [recs[1]["code_sha"]]


def test_select_episodes_mixes_scene_sources_in_proportion() -> None:
    base = load_split_episodes("val_unseen")[0]
    # 6 "a" scenes listed first, then 3 "b" scenes; 2 episodes per scene
    scenes = [f"a{i}" for i in range(6)] + [f"b{i}" for i in range(3)]
    eps = [
        dataclasses.replace(base, episode_id=f"{sc}_{k}", scene_id=sc, task="r2r")
        for sc in scenes
        for k in range(2)
    ]
    plain = select_episodes(eps, 3)
    assert [e.scene_id for e in plain] == ["a0", "a1", "a2"]  # file order: the first source only
    mixed = select_episodes(eps, 3, source_of=lambda sc: sc[0])
    assert sorted(e.scene_id[0] for e in mixed) == ["a", "a", "b"]  # 2:1 like the episode counts
    full = select_episodes(eps, len(eps), source_of=lambda sc: sc[0])
    assert sorted(e.episode_id for e in full) == sorted(e.episode_id for e in eps)  # a permutation
    assert len({e.scene_id for e in full[:9]}) == 9  # still one per scene before a second
    assert select_episodes(eps, 3, source_of=lambda sc: "same") == plain  # one source: file order


def test_selected_episodes_is_what_plan_eval_plans(tmp_path: Path, episodes) -> None:
    cfg = EvalConfig(split="val_unseen", episodes=5, task="objectnav", out_dir=tmp_path, progress=False)
    chosen = selected_episodes(cfg)
    assert len(chosen) == 5 and all(e.task == "objectnav" for e in chosen)
    assert plan_eval(cfg).episodes == chosen
    scenes = dataclasses.replace(cfg, selection="scenes")  # file order per task, no source mixing
    assert selected_episodes(scenes) == select_episodes(load_split_episodes("val_unseen"), 5, "objectnav")
    listed = dataclasses.replace(cfg, episode_list=episodes, episodes=2, task=None)
    assert selected_episodes(listed) == select_episodes(episodes, 2)  # the list, not the split


def test_selection_is_a_resume_key(tmp_path: Path, episodes) -> None:
    run_eval(_cfg(tmp_path, episodes[:1], variants=("frontier",), max_steps=2))
    with pytest.raises(ConfigError, match="selection"):
        run_eval(_cfg(tmp_path, episodes[:1], variants=("frontier",), max_steps=2, selection="scenes"))
    with pytest.raises(ConfigError, match="--selection"):
        EvalConfig(selection="random")


def test_localization_is_a_resume_key_and_old_directories_resume_as_odometry(
    tmp_path: Path, episodes
) -> None:
    run_eval(_cfg(tmp_path, episodes[:1], variants=("frontier",), max_steps=2, localization="odometry"))
    rec = json.loads((tmp_path / "results.jsonl").read_text().splitlines()[0])
    assert rec["localization"] == "odometry" and rec["scan_match_rate"] == 0.0
    with pytest.raises(ConfigError, match="localization: recorded 'odometry', now 'scan_match'"):
        run_eval(_cfg(tmp_path, episodes[:1], variants=("frontier",), max_steps=2))
    # a directory written before the key existed holds raw-odometry results
    cfg_path = tmp_path / "eval_config.json"
    old = json.loads(cfg_path.read_text())
    del old["localization"]
    cfg_path.write_text(json.dumps(old))
    run_eval(_cfg(tmp_path, episodes[:1], variants=("frontier",), max_steps=2, localization="odometry"))


def test_imagination_options_are_a_resume_key_old_directories_resume_at_the_default(
    tmp_path: Path, episodes
) -> None:
    from robot_nav.harness.config import ImaginationOptions

    run_eval(_cfg(tmp_path, episodes[:1], variants=("frontier",), max_steps=2))
    rec = json.loads((tmp_path / "results.jsonl").read_text().splitlines()[0])
    assert rec["imagination"] is None  # frontier has no imagination term
    swept = ImaginationOptions(gate_theta=0.4)
    with pytest.raises(ConfigError, match="imagination_options"):
        run_eval(_cfg(tmp_path, episodes[:1], variants=("frontier",), max_steps=2, imagination_options=swept))
    cfg_path = tmp_path / "eval_config.json"
    old = json.loads(cfg_path.read_text())
    assert old["imagination_options"] == {
        "preset": None,
        "gate_theta": None,
        "selection": None,
        "l1": None,
        "sample_steps": None,
        "frames": "model",
        "reading": None,
        "layer": None,
        "target_scale": None,
        "route_gamma": None,
        "reach": None,
        "decode_every": None,
        "attention": None,
        "imagine_every": None,
        "weights": None,
        "head_weights": None,
    }
    assert rec["imagination_frames"] is None  # named in every record (None: no imagination term)
    del old["imagination_options"]  # written before the key existed: the shipped term
    cfg_path.write_text(json.dumps(old))
    run_eval(_cfg(tmp_path, episodes[:1], variants=("frontier",), max_steps=2))
    # written before sample_steps existed: resumes at the shipped sampler, not at a swept one
    old["imagination_options"] = {"gate_theta": None, "selection": None, "l1": None}
    cfg_path.write_text(json.dumps(old))
    run_eval(_cfg(tmp_path, episodes[:1], variants=("frontier",), max_steps=2))
    # written before true-future frames existed: resumes with the world model's frames, not the oracle's
    old["imagination_options"] = {"gate_theta": None, "selection": None, "l1": None, "sample_steps": None}
    cfg_path.write_text(json.dumps(old))
    run_eval(_cfg(tmp_path, episodes[:1], variants=("frontier",), max_steps=2))
    oracle = ImaginationOptions(frames="oracle")
    with pytest.raises(ConfigError, match="imagination_options"):
        run_eval(
            _cfg(tmp_path, episodes[:1], variants=("frontier",), max_steps=2, imagination_options=oracle)
        )
    steps2 = ImaginationOptions(sample_steps=2)
    with pytest.raises(ConfigError, match="imagination_options"):
        run_eval(
            _cfg(tmp_path, episodes[:1], variants=("frontier",), max_steps=2, imagination_options=steps2)
        )
    for changed in (ImaginationOptions(weights="weights/wm_long.pt"), ImaginationOptions(imagine_every=4)):
        with pytest.raises(ConfigError, match="imagination_options"):
            run_eval(
                _cfg(tmp_path, episodes[:1], variants=("frontier",), max_steps=2, imagination_options=changed)
            )
    with pytest.raises(ConfigError, match="ImaginationOptions"):
        EvalConfig(imagination_options={"gate_theta": 0.4})  # type: ignore[arg-type]
    # written before presets existed, with a variant that reads the preset (vistav2): its term was the
    # "near" one, so it resumes only with --imagination-preset near (summary_only: no episode runs)
    legacy = {**old, "variants": ["vistav2"], "imagination_options": dict(old["imagination_options"])}
    legacy["imagination_options"].pop("preset", None)
    cfg_path.write_text(json.dumps(legacy))
    with pytest.raises(ConfigError, match=r"imagination_options\.preset: recorded 'near', now None"):
        run_eval(_cfg(tmp_path, episodes[:1], variants=("vistav2",), max_steps=2, summary_only=True))
    near = ImaginationOptions(preset="near")
    del legacy["imagination_options"]  # written before imagination options existed at all: the same
    cfg_path.write_text(json.dumps(legacy))
    with pytest.raises(ConfigError, match=r"imagination_options\.preset: recorded 'near', now None"):
        run_eval(_cfg(tmp_path, episodes[:1], variants=("vistav2",), max_steps=2, summary_only=True))
    run_eval(
        _cfg(
            tmp_path,
            episodes[:1],
            variants=("vistav2",),
            max_steps=2,
            summary_only=True,
            imagination_options=near,
        )
    )


def test_pointgoal_row_and_oracle_stop_rows_sit_beside_the_variants(tmp_path: Path, episodes) -> None:
    out = tmp_path / "pg"
    res = run_eval(_cfg(out, episodes[:2], variants=("frontier", "pointgoal")))
    assert res.n_failed == 0
    recs = {r["variant"]: r for r in _lines(out) if r["episode_id"] == episodes[0].episode_id}
    assert any("point goal" in n for n in recs["pointgoal"]["notes"])
    for rec in recs.values():
        m = rec["metrics"]
        assert m["oracle_ne"] <= m["ne"] + 1e-9 and (m["oracle_spl"] > 0) == (m["osr"] == 1.0)
    table = (out / TABLE_FILE).read_text()
    rows = [line for line in table.splitlines() if line.startswith("| ")]
    names = [line.split(" | ")[0][2:] for line in rows]
    assert names[:4] == ["variant", "frontier", "frontier (oracle stop)", "pointgoal"]
    assert "pointgoal (oracle stop)" in names
    summary = json.loads((out / SUMMARY_FILE).read_text())
    assert "oracle_spl" in summary["tasks"]["r2r"]["variants"]["pointgoal"]["metrics"]
    assert "pointgoal" in summary["tasks"]["r2r"]["paired_vs_first"]


def test_pointgoal_gets_no_language_reasoner_even_with_grounding() -> None:
    from robot_nav.agent.planner import PlannerLimits
    from robot_nav.harness.components import ComponentRegistry, preferred_variants

    loaded: list[str] = []

    def reasoner(registry, variant, goal_signal, options):
        loaded.append(variant)
        raise AssertionError("a point-goal agent must not load the language reasoner")

    registry = ComponentRegistry(loaders={"reasoner": reasoner})
    limits = PlannerLimits(v_max=0.5, omega_max=1.5)
    agent, grounding, notes = registry.build_agent("pointgoal", limits, grounding=True)
    assert agent.reasoner is None and grounding == "none" and not loaded
    assert any("point goal" in n for n in notes)
    assert "pointgoal" not in preferred_variants()  # never the "best available" default of `run`


def _record(episode_id: str, ne: float, odometry_error_m: float, variant: str = "frontier") -> dict:
    """A minimal ok eval record (the fields summarize reads)."""
    zeros = dict.fromkeys(("success", "spl", "osr", "success_1m", "spl_1m", "osr_1m", "oracle_spl"), 0.0)
    metrics = dict(episode_id=episode_id, task="r2r", ne=ne, oracle_ne=ne, tl=1.0, ndtw=None, sdtw=None)
    metrics.update(zeros, geodesic_start=5.0, collisions=0, steps=3)
    return dict(
        episode_id=episode_id,
        variant=variant,
        task="r2r",
        status="ok",
        error=None,
        metrics=metrics,
        steps=3,
        stop_reason="step_limit",
        step_times=[0.01, 0.02, 0.03],
        wall_time_s=1.0,
        odometry_error_m=odometry_error_m,
        pose_error_m=odometry_error_m,
    )


def test_results_and_summary_are_strict_json_non_finite_values_null(tmp_path: Path) -> None:
    """NaN / inf in a record (an unreachable goal's NE, no ground truth) are written as null; summarize
    aggregates over the defined values; a metric no episode defines is a null mean in summary.json and
    "–" in the table made from it."""
    path = tmp_path / RESULTS_FILE
    writer = ResultWriter(path)
    writer.write(_record("a", float("inf"), float("nan")))
    writer.write(_record("b", 2.0, 0.5))
    writer.write(_record("c", 4.0, 0.25))
    writer.close()
    lines = path.read_text().splitlines()
    assert [_strict(x)["metrics"]["ne"] for x in lines] == [None, 2.0, 4.0]
    assert _strict(lines[0])["odometry_error_m"] is None
    recs = read_results(path)
    assert recs[0]["metrics"]["ne"] is None and recs[0]["odometry_error_m"] is None
    summary = summarize(recs, ["frontier"], {"split": "val_unseen", "episode_ids": ["a", "b", "c"]})
    e = summary["tasks"]["r2r"]["variants"]["frontier"]
    assert e["metrics"]["ne"]["n"] == 2 and e["metrics"]["ne"]["mean"] == pytest.approx(3.0)
    assert e["pose_error"]["odometry_m"] == pytest.approx(0.375)  # the null one is not a median input
    from robot_nav.outputs import dumps_strict

    loaded = _strict(dumps_strict(summary, indent=2))
    ndtw = loaded["tasks"]["r2r"]["variants"]["frontier"]["metrics"]["ndtw"]
    assert ndtw["n"] == 0 and ndtw["mean"] is None and ndtw["ci_low"] is None
    table = markdown_table(loaded)  # the table also reads a summary back from its file
    row = next(line for line in table.splitlines() if line.startswith("| frontier |"))
    assert "| 3.00 [2.00, 4.00] |" in row  # NE over the two defined episodes


def test_paired_differences_read_back_as_null_show_a_dash() -> None:
    diff = {
        "success": {"mean_diff": None, "ci_low": None, "ci_high": None, "n": 2},
        "spl": {"mean_diff": 0.25, "ci_low": -0.5, "ci_high": 1.0, "n": 2},
    }
    paired = {"vlfm": {"vs": "frontier", "n": 2, "diff": diff}}
    summary = {
        "variants": ["frontier", "vlfm"],
        "config": {},
        "tasks": {"r2r": {"variants": {}, "paired_vs_first": paired}},
    }
    row = next(line for line in markdown_table(summary).splitlines() if line.startswith("| vlfm | 2 |"))
    assert row.startswith("| vlfm | 2 | – | +0.25 [-0.50, +1.00] |")


def test_resume_reads_an_older_results_file_with_nan_as_null(tmp_path: Path, episodes) -> None:
    """A results.jsonl written with NaN / Infinity tokens (before it was strict JSON) resumes: its pairs
    are skipped, and the summary rewritten from it is strict JSON with those values null."""
    out = tmp_path / "ev"
    run_eval(_cfg(out, episodes[:1]))
    rec = json.loads((out / RESULTS_FILE).read_text())
    rec["metrics"]["ne"], rec["odometry_error_m"] = float("nan"), float("inf")
    (out / RESULTS_FILE).write_text(json.dumps(rec, allow_nan=True) + "\n")  # the older writer
    assert "NaN" in (out / RESULTS_FILE).read_text()
    [back] = read_results(out / RESULTS_FILE)
    assert back["metrics"]["ne"] is None and back["odometry_error_m"] is None
    res = run_eval(_cfg(out, episodes[:1]))
    assert (res.n_run, res.n_skipped) == (0, 1)
    summary = _strict((out / SUMMARY_FILE).read_text())
    ne = summary["tasks"]["r2r"]["variants"]["frontier"]["metrics"]["ne"]
    assert ne["n"] == 0 and ne["mean"] is None
    assert "| frontier | 1 |" in (out / TABLE_FILE).read_text()
