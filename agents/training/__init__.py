"""The parts of ``evgym train``, one job per module; :mod:`evgym.agents.train` runs them.

- :mod:`~evgym.agents.training.config`: the YAML hyperparameters, validated;
- :mod:`~evgym.agents.training.rewards`: training rewards rebuilt from infos;
- :mod:`~evgym.agents.training.envs`: the training and evaluation SB3 envs;
- :mod:`~evgym.agents.training.callbacks`: evaluation and training callbacks;
- :mod:`~evgym.agents.training.run_folder`: the run folder's layout;
- :mod:`~evgym.agents.training.report`: ``report.json`` and ``report.md``.
"""
