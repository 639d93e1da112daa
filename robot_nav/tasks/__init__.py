"""Tasks: VLN-CE episodes (R2R-style and object-goal), instruction generation, splits, and metrics.

Public surface:
    robot_nav.tasks.episodes      Episode, Goal, Instruction, EpisodeInfo, EpisodeSet, load_episodes,
                                  save_episodes
    robot_nav.tasks.splits        load_split(split), episode_file(split), filter_available, stale_scenes
    robot_nav.tasks.generate      GenerationConfig, generate_scene_episodes, generate_split, check_episode
    robot_nav.tasks.instructions  generate_instruction, describe_path, instruction_stats, vocabulary_overlap
    robot_nav.tasks.metrics       Trajectory, EpisodeMetrics, evaluate_episode, goal_distance_fn, aggregate,
                                  compare_paired, MetricsConfig, BootstrapConfig

    robot-nav episodes stats --split val_unseen --json
"""
