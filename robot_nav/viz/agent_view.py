"""The agent's view of a closed-loop run in Rerun: `AgentRecorder` (a RunRecorder plus, per decision, the
map, V_prior, candidates, imagination and control) and `agent_blueprint()` (its viewer layout).

It reads the agent's per-decision `StepInfo` and the harness's robot proxy by their attributes only (this
room sits below the agent; see docs/architecture.md), so any object with those fields can be logged.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np

from robot_nav.robot.kinematics import relative_poses
from robot_nav.robot.types import Observation, Pose2D, VelocityProfile
from robot_nav.viz.recorder import import_rerun


def targets_text(
    head: str,
    value_header: str,
    candidates: Any,
    pre: Any,
    scores: Any,
    values: list[str],
    k_best: int | None,
) -> str:
    """The `agent/imagination/targets` text: one row per target, best pre-score + term first, its value
    column `values` (under `value_header`), and why the chosen one (`k_best`) beat the runner-up."""
    pre, scores = np.asarray(pre, dtype=np.float64), np.asarray(scores, dtype=np.float64)
    order = np.argsort(-(pre + scores))
    lines = [head, f"rank | target (odom) | pre | {value_header} | term | pre + term"]
    for rank, k in enumerate(order):
        c = candidates[k]
        tag = " <- chosen" if k == k_best else ""
        goal = " goal" if c.is_goal else ""
        lines.append(
            f"{rank} | ({c.target[0]:.2f}, {c.target[1]:.2f}){goal} | {pre[k]:.2f} | {values[k]} | "
            f"{scores[k]:+.2f} | {pre[k] + scores[k]:.2f}{tag}"
        )
    if k_best is not None and len(order) > 1:
        alt = next(k for k in order if k != k_best)
        lines.append(
            f"chosen over the runner-up by {pre[k_best] - pre[alt]:+.2f} pre-score and "
            f"{scores[k_best] - scores[alt]:+.2f} imagination"
        )
    return "\n".join(lines)


def _colormap(values01: np.ndarray, cmap: int) -> np.ndarray:
    """(...,) values in [0, 1] -> (..., 3) uint8 RGB through an OpenCV colormap."""
    import cv2

    v = np.clip(np.nan_to_num(np.asarray(values01, dtype=np.float64)), 0.0, 1.0)
    u8 = (v * 255).round().astype(np.uint8).reshape(-1, 1)
    bgr = cv2.applyColorMap(u8, cmap).reshape(*v.shape, 3)
    return np.ascontiguousarray(bgr[..., ::-1])


def _yaw_quat(yaw: float) -> list[float]:  # xyzw
    return [0.0, 0.0, math.sin(yaw / 2.0), math.cos(yaw / 2.0)]


def agent_blueprint() -> Any:
    """Viewer layout of a run: 3D world | map, V_prior, camera | control, latency, scores, events."""
    rrb = import_rerun().blueprint
    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Spatial3DView(name="world", origin="world"),
            rrb.Vertical(
                rrb.Spatial2DView(name="map (odom) + candidates", origin="agent/map"),
                rrb.Spatial2DView(name="V_prior + candidates", origin="agent/v_prior"),
                rrb.Spatial2DView(name="rgb", origin="world/robot/camera", contents=["$origin/rgb"]),
                rrb.Spatial2DView(name="depth", origin="world/robot/camera", contents=["$origin/depth"]),
            ),
            rrb.Vertical(
                rrb.TimeSeriesView(name="v [m/s] commanded vs limited", origin="control/v"),
                rrb.TimeSeriesView(name="omega [rad/s] commanded vs limited", origin="control/omega"),
                rrb.TimeSeriesView(name="agent latency [s]", origin="agent/latency"),
                rrb.TimeSeriesView(name="real-time: misses, latency [s] (--realtime)", origin="realtime"),
                rrb.TimeSeriesView(name="scores / goal", origin="agent/score"),
                rrb.TimeSeriesView(name="scan matching: score, accepted", origin="agent/localization"),
                rrb.TextLogView(name="events", origin="events"),
            ),
            rrb.Vertical(  # imagination variants (vista / vistav2); empty otherwise
                rrb.Spatial2DView(
                    name="imagined frames (rows: candidates, cols: tau)", origin="agent/imagination/frames"
                ),
                rrb.Spatial2DView(name="chosen: imagined | real", origin="agent/imagination/chosen"),
                rrb.Spatial2DView(name="V_img (ego, x up) + gate", origin="agent/imagination/v_img"),
                rrb.Spatial2DView(name="fused l1 V_img + l2 V_prior (ego)", origin="agent/imagination/fused"),
                rrb.TextDocumentView(name="gate", origin="agent/imagination/gate"),
            ),
            column_shares=[2, 1, 1, 1],
        ),
        collapse_panels=True,
    )


class AgentRecorder:
    """A `robot_nav.viz.RunRecorder` (composition) plus the agent's view of each decision.

    Entities added to RunRecorder's layout:
        world/odom                        static T_map_odom (ground-truth pose at reset): the agent's frame
        world/odom/frontiers              frontier targets (points, radius ~ gain)
        world/odom/plan/candidates        final beam candidates' x_tau (LineStrips3D, colour = total score)
        world/odom/plan/chosen            the executed candidate; world/odom/plan/path its grid path
        world/odom/goal                   grounded goal (when the reasoner has one)
        world/task/{goals,reference_path} the episode's goals (with radius circles) and reference path
        agent/map                         explored/free/navigable/obstacle/frontier composite (image, +y up)
        agent/map/{candidates,chosen,robot,frontiers}   the same overlays in map pixels
        agent/v_prior (+ overlays)        V_prior as an inferno image (vlfm and later)
        agent/action/{dx,dy,dtheta}       chosen action; agent/mode changes as events
        agent/latency/{mapping,reasoner,planning,scoring,total} [s]; agent/score/*; agent/goal/*
        world/estimate, world/trajectory/estimate   the pose the agent mapped each frame with (map frame)
        agent/localization/{score,predicted_score,accepted,points}   the scan matcher's decision per frame
    Control series (commanded vs limited v, omega; wheels) come from RunRecorder.log_profile.
    """

    def __init__(self, path: Path, *, config: object, name: str, instruction: str, every: int = 1) -> None:
        from robot_nav.viz import RunRecorder

        self.rr = import_rerun()
        self.rec = RunRecorder(path, recording_name=name, config=config)
        self.rec.stream.send_blueprint(agent_blueprint())
        self.every = max(1, int(every))
        self._mode: str | None = None
        self._route_index: int | None = None  # route step last logged as an event
        # (decision step due, tau, imagined rgb) of the chosen candidate, compared with the real view then
        self._pending: list[tuple[int, int, np.ndarray]] = []
        self._imagination_config_logged = False
        self.rec.log(
            "task/instruction",
            self.rr.TextDocument(instruction, media_type=self.rr.MediaType.TEXT),
            static=True,
        )

    # ------------------------------------------------------------------ static
    def log_static(self, scene: Any, spec: Any, odom_origin: Pose2D, episode: Any | None) -> None:
        rr, rec = self.rr, self.rec
        rec.log_scene(scene)
        rec.log_camera(spec.intrinsics, spec.T_base_camera)
        rec.log_config(spec, name="robot_spec")
        rec.log(
            "world/odom",
            rr.Transform3D(
                translation=[odom_origin.x, odom_origin.y, 0.0], quaternion=_yaw_quat(odom_origin.yaw)
            ),
            static=True,
        )
        if episode is not None:
            goals = episode.goals_xy()
            circles = []
            for gx, gy in goals:
                a = np.linspace(0, 2 * math.pi, 48)
                r = episode.success_radius
                circles.append(np.column_stack([gx + r * np.cos(a), gy + r * np.sin(a), np.full(48, 0.02)]))
            rec.log(
                "world/task/goals",
                rr.Points3D(
                    np.column_stack([goals, np.full(len(goals), 0.05)]), radii=0.08, colors=[(230, 40, 40)]
                ),
                static=True,
            )
            rec.log(
                "world/task/goal_radius",
                rr.LineStrips3D(circles, colors=[(230, 40, 40)], radii=0.01),
                static=True,
            )
            ref = episode.reference_path_array()
            rec.log(
                "world/task/reference_path",
                rr.LineStrips3D(
                    [np.column_stack([ref[:, :2], np.full(len(ref), 0.03)])],
                    colors=[(240, 200, 40)],
                    radii=0.015,
                ),
                static=True,
            )
        rec.log_event(f"reset at {odom_origin}; episode {episode.episode_id if episode else '(free text)'}")

    # ------------------------------------------------------------------ per decision
    def log_decision(self, robot: Any, info: Any, profile: VelocityProfile | None) -> None:
        rec = self.rec
        obs = robot.last_obs
        assert obs is not None
        rec.log_step(
            info.step, obs, gt=robot.last_gt, base_pose_3d=robot.last_pose3d, odom_in_map=robot.last_odom_map
        )
        if profile is not None:
            rec.log_profile(profile, obs.stamp)
        origin = getattr(robot.sim, "odom_origin", None)
        if origin is not None:  # the pose the agent mapped this frame with (scan-matched or raw odometry)
            rec.log_estimate(origin.compose(info.map_state.pose))
        if info.localization is not None:
            m = info.localization
            rec.log_scalar("agent/localization/score", m.score)
            rec.log_scalar("agent/localization/predicted_score", m.predicted_score)
            rec.log_scalar("agent/localization/accepted", float(m.accepted))
            rec.log_scalar("agent/localization/points", m.n_points)
        t = info.timings
        for key, value in (
            ("mapping", t.mapping_s),
            ("reasoner", t.reasoner_s),
            ("planning", t.planning_s),
            ("scoring", t.scoring_s),
            ("total", t.total_s),
        ):
            rec.log_scalar(f"agent/latency/{key}", value)
        a = info.action
        rec.log_scalar("agent/action/dx", a.dx)
        rec.log_scalar("agent/action/dy", a.dy)
        rec.log_scalar("agent/action/dtheta", a.dtheta)
        rec.log_scalar("agent/goal/confidence", info.goal.confidence)
        if math.isfinite(info.goal.distance):
            rec.log_scalar("agent/goal/distance", info.goal.distance)
        route = getattr(info, "route", None)
        if route is not None and route.steps:  # instruction progress: the clause being followed
            rec.log_scalar("agent/route/step", float(route.index))
            if route.index != self._route_index:
                st = route.steps[route.index]
                turn = f", turn {st.turn}" if st.turn else ""
                lms = f", reach {' / '.join(st.phrases)}" if st.phrases else ""
                rec.log_event(
                    f"step {info.step}: route step {route.index + 1}/{len(route.steps)} ({route.advanced_by})"
                    f": {st.text!r}{turn}{lms}"
                )
                self._route_index = route.index
        mode = info.mode.value
        if mode != self._mode:
            extra = f" ({info.stop.reason.value})" if info.action.stop else ""
            rec.log_event(f"step {info.step}: mode {mode}{extra}")
            self._mode = mode
        plan = info.plan
        if plan is not None and plan.candidates:
            rec.log_scalar("agent/score/best_total", float(plan.total_scores[0]))
            rec.log_scalar("agent/score/best_base", float(plan.base_scores[0]))
            for k, name in enumerate(info.term_names):
                if info.term_scores.shape[1]:
                    rec.log_scalar(f"agent/score/{name}", float(info.term_scores[k, 0]))
        if info.step % self.every == 0 or info.action.stop:
            self._log_maps(info)
        self._log_imagination(info, obs)

    def _log_maps(self, info: Any) -> None:
        rr, rec = self.rr, self.rec
        m = info.map_state
        h, w = m.shape
        img = np.full((h, w, 3), 70, dtype=np.uint8)  # unexplored
        img[m.explored] = (170, 170, 170)  # explored, inflated zone
        img[m.navigable] = (225, 235, 225)
        img[m.obstacle] = (20, 20, 20)
        for f in m.frontiers:
            img[f.cells[:, 0], f.cells[:, 1]] = (40, 120, 240)
        rec.log("agent/map", rr.Image(np.ascontiguousarray(img[::-1])).compress(jpeg_quality=90))

        def px(xy: np.ndarray) -> np.ndarray:  # odom (x, y) -> image (u, v) of the flipped map
            xy = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
            return np.column_stack(
                [(xy[:, 0] - m.origin[0]) / m.resolution, h - (xy[:, 1] - m.origin[1]) / m.resolution]
            )

        pose = np.array([[m.pose.x, m.pose.y]])
        overlays: dict[str, Any] = {"robot": rr.Points2D(px(pose), radii=3.0, colors=[(230, 40, 40)])}
        if m.frontiers:
            targets = np.array([f.target for f in m.frontiers])
            gains = np.array([f.gain for f in m.frontiers])
            overlays["frontiers"] = rr.Points2D(
                px(targets), radii=2.5, colors=[(250, 160, 20)], labels=[f"gain {g:.1f} m²" for g in gains]
            )
            rec.log(
                "world/odom/frontiers",
                rr.Points3D(
                    np.column_stack([targets, np.full(len(targets), 0.05)]),
                    radii=np.clip(0.03 + 0.01 * gains, 0.03, 0.2),
                    colors=[(250, 160, 20)],
                    labels=[f"frontier {f.id}: gain {f.gain:.1f} m²" for f in m.frontiers],
                ),
            )
        else:
            rec.log("world/odom/frontiers", rr.Clear(recursive=False))
        plan = info.plan
        if plan is not None and plan.candidates:
            total = np.asarray(plan.total_scores, dtype=np.float64)
            span = float(total.max() - total.min())
            norm = (total - total.min()) / span if span > 0 else np.ones_like(total)
            colors = _colormap(norm, _cv2_const("COLORMAP_VIRIDIS"))
            strips = [np.vstack([pose, c.poses[:, :2]]) for c in plan.candidates]
            labels = []
            for k in range(len(plan.candidates)):
                terms = ", ".join(
                    f"{n} {info.term_scores[i, k]:+.2f}"
                    for i, n in enumerate(info.term_names)
                    if info.term_scores.shape[1]
                )
                labels.append(
                    f"#{k} S={total[k]:.2f} (S_base {plan.base_scores[k]:.2f}{', ' + terms if terms else ''})"
                )
            rec.log(
                "world/odom/plan/candidates",
                rr.LineStrips3D(
                    [np.column_stack([s, np.full(len(s), 0.04)]) for s in strips],
                    colors=colors,
                    radii=0.012,
                    labels=labels,
                ),
            )
            best = plan.candidates[0]
            chosen3 = np.column_stack([strips[0], np.full(len(strips[0]), 0.06)])
            rec.log(
                "world/odom/plan/chosen",
                rr.LineStrips3D([chosen3], colors=[(230, 40, 40)], radii=0.025, labels=[labels[0]]),
            )
            if len(best.path) > 1:
                rec.log(
                    "world/odom/plan/path",
                    rr.LineStrips3D(
                        [np.column_stack([best.path, np.full(len(best.path), 0.02)])],
                        colors=[(240, 120, 200)],
                        radii=0.01,
                    ),
                )
            overlays["candidates"] = rr.LineStrips2D(
                [px(s) for s in strips], colors=colors, radii=0.8, labels=labels
            )
            overlays["chosen"] = rr.LineStrips2D([px(strips[0])], colors=[(230, 40, 40)], radii=1.5)
        else:
            for child in ("candidates", "chosen", "path"):  # flat clears (recursive ones are deprecated)
                rec.log(f"world/odom/plan/{child}", rr.Clear(recursive=False))
            for key in ("candidates", "chosen"):
                overlays[key] = rr.Clear(recursive=False)
        if info.goal.xy is not None:
            rec.log(
                "world/odom/goal",
                rr.Points3D(
                    [[info.goal.xy[0], info.goal.xy[1], 0.1]],
                    radii=0.1,
                    colors=[(200, 40, 200)],
                    labels=[f"goal conf {info.goal.confidence:.2f}"],
                ),
            )
        for key, arch in overlays.items():
            rec.log(f"agent/map/{key}", arch)
        if info.v_prior is not None and info.v_prior.shape == (h, w):
            vp = _colormap(info.v_prior[::-1], _cv2_const("COLORMAP_INFERNO"))
            rec.log("agent/v_prior", rr.Image(vp).compress(jpeg_quality=90))
            for key, arch in overlays.items():
                rec.log(f"agent/v_prior/{key}", arch)

    def _log_imagination(self, info: Any, obs: Observation) -> None:
        """Imagination term debug (vista / vistav2): imagined frames per candidate, the chosen candidate's
        imagined frames next to what the robot saw tau*stride decisions later, V_img / V_prior / fused maps
        on the egocentric grid (x forward = up), the candidate fan on them, sigma_A and gate decisions."""
        import cv2

        rr, rec = self.rr, self.rec
        due = [p for p in self._pending if p[0] <= info.step]
        self._pending = [p for p in self._pending if p[0] > info.step]
        for step, tau, imagined in due:
            if step == info.step:  # the real view at the step the imagined frame predicted
                R = imagined.shape[0]
                real = cv2.resize(obs.rgb, (R, R), interpolation=cv2.INTER_AREA)
                pair = np.concatenate([imagined, np.full((R, 2, 3), 255, np.uint8), real], axis=1)
                rec.log(f"agent/imagination/chosen/tau{tau}", rr.Image(pair))
        debug = next((d for d in info.term_debug if d is not None and hasattr(d, "decoded_steps")), None)
        if debug is None:
            reuse = next((d for d in info.term_debug if d is not None and hasattr(d, "source_step")), None)
            if reuse is not None:
                self._log_reuse(info, reuse)
            return
        d: Any = debug
        if not self._imagination_config_logged and getattr(d, "config", None) is not None:
            rec.log_config(d.config, name="imagination_config")
            if d.head:
                rec.log_event(f"I2V head: {d.head}")
            self._imagination_config_logged = True
        rec.log_scalar("agent/latency/rollout", float(d.rollout_s))
        rec.log_scalar("agent/latency/i2v", float(d.i2v_s))
        K = len(d.candidates)
        if K == 0:
            return
        chosen = info.chosen
        k_best = next((k for k, c in enumerate(d.candidates) if c is chosen), None)
        if k_best is None and chosen is not None and getattr(d, "layer", "final") == "first":
            # first-layer imagination: one (extended) candidate per target; the chosen one is its target's
            k_best = next((k for k, c in enumerate(d.candidates) if c.target == chosen.target), None)
        if k_best is not None:
            for j, tau in enumerate(d.decoded_steps):
                self._pending.append((info.step + d.pose_index[j] + 1, int(tau), d.rgb[k_best, j]))
        if not (info.step % self.every == 0 or info.action.stop):
            return
        rows = [np.concatenate(list(d.rgb[k]), axis=1) for k in range(K)]  # (R, H'*R, 3) per candidate
        rec.log("agent/imagination/frames", rr.Image(np.concatenate(rows, axis=0)))
        lines = [f"step {d.step} ({d.variant}): gate threshold sigma <= {d.threshold:.4g}"]
        for k in range(K):
            tag = "chosen" if k == k_best else ""
            gate_txt = "kept" if d.keep[k] else "GATED"
            lines.append(
                f"row {k}: sigma_A {d.sigma[k]:.4f} {gate_txt}, raw {d.raw[k]:.3f}, "
                f"term {d.scores[k]:+.3f} {tag}"
            )
        rec.log("agent/imagination/gate", rr.TextDocument("\n".join(lines)))
        rec.log_scalar("agent/imagination/gated_fraction", float(1.0 - d.keep.mean()))
        G, res, half = d.grid.cells, d.grid.resolution, 0.5 * d.grid.size

        def ego_img(v: np.ndarray) -> np.ndarray:  # [iy, ix] (x fwd, y left) -> image with x up, y left
            return np.ascontiguousarray(np.asarray(v, dtype=np.float64).T[::-1, ::-1])

        def ego_px(p: np.ndarray) -> np.ndarray:  # egocentric (x, y) -> (u, v) pixels of ego_img
            return np.column_stack([G - (p[:, 1] + half) / res, G - (p[:, 0] + half) / res])

        strips = [
            ego_px(np.vstack([[0.0, 0.0], relative_poses(c.poses, d.ego)[:, :2]])) for c in d.candidates
        ]
        colors = [(40, 200, 60) if d.keep[k] else (220, 40, 40) for k in range(K)]
        labels = [f"row {k}: {'kept' if d.keep[k] else 'gated'} {d.scores[k]:+.2f}" for k in range(K)]
        maps = {"v_img": d.v_img_fused, "fused": d.fused_map, "v_prior": d.v_prior_ego}
        if d.v_img_fused is None and d.frame_scores is not None:  # vista: no map, only frame scores
            for k in range(K):
                rec.log_scalar(f"agent/imagination/frame_score/row{k}", float(d.frame_scores[k].mean()))
        for name, grid in maps.items():
            if grid is None:
                continue
            g = np.asarray(grid, dtype=np.float64)
            span = float(g.max() - g.min())
            norm = (g - g.min()) / span if span > 0 else np.zeros_like(g)
            img = _colormap(ego_img(norm), _cv2_const("COLORMAP_INFERNO"))
            rec.log(f"agent/imagination/{name}", rr.Image(img))
            rec.log(
                f"agent/imagination/{name}/candidates",
                rr.LineStrips2D(strips, colors=colors, radii=0.4, labels=labels),
            )
        self._log_imagination_targets(info, d, k_best, ego_img, ego_px)

    def _log_imagination_targets(
        self, info: Any, d: Any, k_best: int | None, ego_img: Any, ego_px: Any
    ) -> None:
        """Per decision, per imagined target: the region its value was read from (`agent/imagination/read`:
        V_img of each candidate over the cells it was read from, unobserved region cells grey, its route),
        and why the chosen target won (`agent/imagination/targets`: pre-score + imagination term per
        target, the frames' source, the layer, the camera's blind zone)."""
        rr, rec = self.rr, self.rec
        K = len(d.candidates)
        regions = getattr(d, "regions", None)
        if regions is not None and d.v_img is not None and d.observed is not None:
            G = d.grid.cells
            img = np.full((G, G, 3), 40, dtype=np.uint8)
            best = np.full((G, G), -1.0)
            for k in range(K):
                read = regions[k] & d.observed[k]
                img[ego_img(regions[k] & ~d.observed[k]) > 0.5] = (110, 110, 110)  # in the region, unseen
                v = np.where(read, np.asarray(d.v_img[k], dtype=np.float64), -1.0)
                best = np.maximum(best, v)
            seen = best >= 0
            if seen.any():
                col = _colormap(ego_img(np.clip(best, 0.0, 1.0)), _cv2_const("COLORMAP_INFERNO"))
                mask = ego_img(seen.astype(np.float64)) > 0.5
                img[mask] = col[mask]
            rec.log("agent/imagination/read", rr.Image(img))
            routes = [ego_px(np.asarray(r)) for r in getattr(d, "routes_ego", ())]
            if routes:
                cols = [(230, 40, 40) if k == k_best else (40, 200, 60) for k in range(len(routes))]
                labs = [
                    f"target {k}: read {d.raw[k]:.3f} over {int(d.region_cells[k])} cells"
                    for k in range(len(routes))
                ]
                rec.log(
                    "agent/imagination/read/routes",
                    rr.LineStrips2D(routes, colors=cols, radii=0.5, labels=labs),
                )
        pre = getattr(d, "pre_scores", None)
        if pre is None:
            return
        fl = getattr(d, "floor", None)
        head = (
            f"step {d.step}: {getattr(d, 'frames', 'model')} frames, layer {getattr(d, 'layer', 'final')}, "
            f"reading {getattr(d, 'reading', 'poses')}; target gap {d.target_gap:.2f}"
        )
        if fl is not None:
            head += f"; floor seen from {fl.blind_from_base:.2f} m ahead of each imagined pose"
        values = [f"{d.raw[k]:.3f}" + ("" if d.keep[k] else " (gated)") for k in range(K)]
        text = targets_text(head, "read V_img", d.candidates, pre, d.scores, values, k_best)
        rec.log("agent/imagination/targets", rr.TextDocument(text))

    def _log_reuse(self, info: Any, r: Any) -> None:
        """A decision between imagined ones (`ReuseDebug`): why the chosen target won with the values each
        target took from the last imagined decision (`agent/imagination/targets`); the frames and the read
        region shown stay those of that decision."""
        rr, rec = self.rr, self.rec
        rec.log_scalar("agent/imagination/reused", 1.0)
        if not (info.step % self.every == 0 or info.action.stop) or not len(r.candidates):
            return
        chosen = info.chosen
        targets = [c.target for c in r.candidates]
        k_best = targets.index(chosen.target) if chosen is not None and chosen.target in targets else None
        head = (
            f"step {r.step}: values reused from the imagined decision {r.source_step} (its frames and read "
            f"region are the ones shown; nearest imagined target within {r.reuse_radius:.2f} m); "
            f"target gap {r.target_gap:.2f}"
        )
        values = [
            f"{r.raw[k]:.3f} ({r.source_distance[k]:.2f})" if r.scored[k] else "none"
            for k in range(len(r.candidates))
        ]
        text = targets_text(
            head, "reused V_img (from, m)", r.candidates, r.pre_scores, r.scores, values, k_best
        )
        rec.log("agent/imagination/targets", rr.TextDocument(text))

    # ------------------------------------------------------------------ end
    def log_result(self, result: Any) -> None:
        out = result.to_json()
        out.pop("step_times", None)
        self.rec.log_config(out, name="result")
        m = result.metrics
        text = f"done: {result.steps} steps, stop={result.stop_reason}, collisions {result.collisions}"
        if m is not None:
            text += f", success {m.success:.0f}, SPL {m.spl:.2f}, NE {m.ne:.2f} m"
        self.rec.log_event(text)

    def close(self) -> None:
        self.rec.close()


def _cv2_const(name: str) -> int:
    import cv2

    return int(getattr(cv2, name))


__all__ = ["AgentRecorder", "agent_blueprint"]
