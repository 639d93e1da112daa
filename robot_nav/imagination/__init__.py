"""Imagination: RGB-D VAE, CDiT world model, diffusion sampler + distillation, rollouts, training.

Public surface (see docs/world_model.md):

- `robot_nav.imagination.checkpoint.load_world_model(path, dtype=...) -> rollout.WorldModel`
- `WorldModel.rollout(context_frames, actions (K, H, 4), text (384,), samples, decode_every)`
  -> `RolloutResult`
- `robot_nav.imagination.data`: `ShardWriter`, `Trajectory`, `WindowDataset`, `load_manifest`,
  `frames_to_tensor`
- `robot_nav.imagination.cdit`: `CDiT`, `CDiTConfig`, `CDiT_models` (tiny / small / base)
- `robot_nav.imagination.evaluate`: psnr, ssim, depth_abs_rel, depth_delta, forward_warp, run_eval_wm
- CLI: `robot-nav collect`, `robot-nav train {vae,world-model,distill,cache-latents,export}`,
  `robot-nav eval-wm`
"""
