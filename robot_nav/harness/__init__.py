"""Run harness: everything that puts the agent in the simulator and measures it.

- `config.py`: `RunConfig`, `ImaginationOptions`; `components.py`: `ComponentRegistry` (weights loaded once);
- `run.py`: `execute_run(config, episode, hooks=RunHooks(...))`; `results.py`: `RunResult.to_record()`;
- `watched.py`: `WatchedRobot`; `evaluate.py`, `robustness.py`: many runs in parallel, paired tables;
- `probe.py`: eval episodes with a per-decision probe (`run_probe_eval`) for decision-level benchmarks;
- `cli.py`: `robot-nav run | eval | robustness` (the cli layer).
"""
