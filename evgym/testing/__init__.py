"""Shipped conformance suite for the evgym envs (see :mod:`evgym.testing.conformance`)
and the batch conformance checks of the physics (see :mod:`evgym.testing.batch`;
hypothesis strategies for them in :mod:`evgym.testing.strategies`, which needs
hypothesis)."""

from evgym.testing.batch import (
    check_replay_rows,
    check_rows_independent,
    check_step_rows,
    float_leaf_paths,
    perturbed,
)
from evgym.testing.conformance import (
    action_modes,
    check_all,
    check_determinism,
    check_gymnasium,
    check_pickle,
    check_sb3,
    check_vector_matches_single,
    env_variants,
    registered_ids,
)

__all__ = [
    "action_modes",
    "check_all",
    "check_determinism",
    "check_gymnasium",
    "check_pickle",
    "check_replay_rows",
    "check_rows_independent",
    "check_sb3",
    "check_step_rows",
    "check_vector_matches_single",
    "env_variants",
    "float_leaf_paths",
    "perturbed",
    "registered_ids",
]
