"""Evaluation in the simulation: where a policy (or a retimed dataset) meets the physics.

- :mod:`.rollout`: one closed-loop trial (``policy.act(obs)`` -> ``env.step``), its spec.
- :mod:`.runner`: the validated :class:`~.runner.EvalConfig`, run checks, the paired trial
  plan, the worker pool and the report files (``egospeedup eval``).
- :mod:`.replay`: open-loop replay of a retimed file (``egospeedup eval --replay``).
- :mod:`.grasp`: the grasp timing of a trial (close height, speed, tracking, lift).
- :mod:`.stats`: trial statistics, pairing and paired t-tests (pure; no torch or mujoco).
- :mod:`.results`: finished evaluations loaded from eval.json and merged per task.
- :mod:`.report`: one table renderer, the evaluation table, Tables I and II, the grasp
  and paired tables, and ``egospeedup report``'s files.
- :mod:`.figures`: the report's figures (failures by phase, tempo per method).
- :mod:`.video`: MP4 rendering of trials.
"""
