"""Evaluation in the simulation: where a policy (or a retimed dataset) meets the physics.

- :mod:`.rollout`: one closed-loop trial (``policy.act(obs)`` -> ``env.step``), its spec.
- :mod:`.runner`: the validated :class:`~.runner.EvalConfig`, run checks, the paired trial
  plan, the worker pool and the report files (``egospeedup eval``).
- :mod:`.replay`: open-loop replay of a retimed file (``egospeedup eval --replay``).
- :mod:`.stats`: trial statistics and paired t-tests (pure; no torch or mujoco).
- :mod:`.report`: one table renderer, the evaluation table, Tables I and II, figures.
- :mod:`.video`: MP4 rendering of trials.
"""
