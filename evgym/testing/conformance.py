"""Conformance checks for every registered ``evgym/`` env, shipped with the library.

Use them on the bundled envs, on an env you registered under ``evgym/``, or on a
variant with your own keyword arguments::

    from evgym.testing import check_all, env_variants
    for env_id, kwargs in env_variants():
        check_all(env_id, **kwargs)

Each check raises :class:`AssertionError` with a message saying what differed and
how to fix it (as PettingZoo's shipped API tests do):

- :func:`check_gymnasium`: ``gymnasium.utils.env_checker.check_env``; any
  warning it emits is a failure.
- :func:`check_sb3`: ``stable_baselines3.common.env_checker.check_env``
  (needs stable-baselines3, the ``rl`` extra); warnings other than SB3's advice
  to use a [-1, 1] Box action space are failures.
- :func:`check_determinism`: two same-seed rollouts with seeded random actions
  match exactly (observation, reward, terminated, truncated, numeric info), and
  every observation of them lies in the observation space.
- :func:`check_pickle`: a pickle round-trip mid-episode continues identically.
- :func:`check_vector_matches_single`: the native vector env equals N single
  envs seeded ``seed + i``, step by step, autoresets included.
"""

from __future__ import annotations

import gc
import pickle
import warnings
from collections.abc import Iterator
from typing import Any

import gymnasium
import numpy as np

NAMESPACE = "evgym/"

# SB3 recommends [-1, 1] Box actions; a regen fraction in [0, 1] is a documented
# design choice of the envs, so this one recommendation is not a failure.
SB3_ALLOWED_WARNINGS = ("We recommend you to use a symmetric and normalized Box action space",)


# --------------------------------------------------------------------------- discovery


def registered_ids() -> list[str]:
    """Every registered Gymnasium id in the ``evgym/`` namespace, sorted."""
    import evgym.envs  # noqa: F401  (registers the bundled ids)

    return sorted(i for i in gymnasium.registry if i.startswith(NAMESPACE))


def _env_class(env_id: str):
    spec = gymnasium.spec(env_id)
    entry = spec.entry_point
    if isinstance(entry, str):
        from gymnasium.envs.registration import load_env_creator

        entry = load_env_creator(entry)
    return entry


def action_modes(env_id: str) -> tuple[str, ...]:
    """The ``action_mode`` values the env of ``env_id`` accepts (empty if it has none)."""
    return tuple(getattr(_env_class(env_id), "ACTION_MODES", ()))


def env_variants(**kwargs: Any) -> Iterator[tuple[str, dict]]:
    """``(env_id, kwargs)`` for every registered evgym id and each of its action modes.

    ``kwargs`` are added to every variant (e.g. ``cycles=["udds"]`` for speed).
    """
    for env_id in registered_ids():
        modes = action_modes(env_id)
        if not modes:
            yield env_id, dict(kwargs)
        for mode in modes:
            yield env_id, {**kwargs, "action_mode": mode}


def _label(env_id: str, kwargs: dict) -> str:
    args = ", ".join(f"{k}={v!r}" for k, v in kwargs.items())
    return f"{env_id}({args})"


# --------------------------------------------------------------------------- comparisons


def _first_difference(a, b, path: str = "") -> str | None:
    """Where two (nested) results differ, or None when they are exactly equal."""
    if isinstance(a, dict) or isinstance(b, dict):
        if not (isinstance(a, dict) and isinstance(b, dict)):
            return f"{path}: {type(a).__name__} vs {type(b).__name__}"
        if a.keys() != b.keys():
            return f"{path}: keys differ: {sorted(set(a) ^ set(b), key=str)}"
        for k in a:
            d = _first_difference(a[k], b[k], f"{path}[{k!r}]")
            if d:
                return d
        return None
    if isinstance(a, str) or isinstance(b, str) or a is None or b is None:
        return None if a == b else f"{path}: {a!r} vs {b!r}"
    x, y = np.asarray(a), np.asarray(b)
    if x.shape != y.shape:
        return f"{path}: shape {x.shape} vs {y.shape}"
    if x.dtype == object or y.dtype == object:
        for i, (u, v) in enumerate(zip(x.reshape(-1), y.reshape(-1), strict=True)):
            d = _first_difference(u, v, f"{path}[{i}]")
            if d:
                return d
        return None
    if x.dtype != y.dtype:
        return f"{path}: dtype {x.dtype} vs {y.dtype}"
    same = (x == y) | (np.isnan(x) & np.isnan(y)) if x.dtype.kind == "f" else (x == y)
    if np.all(same):
        return None
    i = int(np.flatnonzero(~np.asarray(same).reshape(-1))[0])
    return (f"{path}: element {i}: {x.reshape(-1)[i].item()!r} vs {y.reshape(-1)[i].item()!r}"
            + (f" (max |diff| {np.max(np.abs(x - y)):.3g})" if x.dtype.kind in "fiu" else ""))


def _obs_name(env, index: int) -> str:
    names = getattr(env.unwrapped, "observation_names", None)
    return f" ({names[index]!r})" if names and index < len(names) else ""


def _assert_same_transition(what: str, step: int, env, t1: tuple, t2: tuple, hint: str,
                            compare_info: bool = True) -> None:
    labels = ("observation", "reward", "terminated", "truncated", "info")
    for name, u, v in zip(labels, t1, t2, strict=True):
        if name == "info" and not compare_info:
            continue
        d = _first_difference(u, v, name)
        if d is None:
            continue
        extra = ""
        if name == "observation":
            x, y = np.asarray(u).reshape(-1), np.asarray(v).reshape(-1)
            if x.shape == y.shape:
                bad = np.flatnonzero(x != y)
                if bad.size:
                    extra = _obs_name(env, int(bad[0]))
        raise AssertionError(f"{what}: step {step}: {d}{extra}. {hint}")


# --------------------------------------------------------------------------- the checks


def _fail_on_warnings(caught, label: str, allowed=()) -> None:
    bad = [w for w in caught
           if not any(a in str(w.message) for a in allowed)]
    if bad:
        messages = "; ".join(f"{w.category.__name__}: {w.message}" for w in bad)
        raise AssertionError(f"{label}: the env checker warned: {messages}. Fix the env so that "
                             "the checker runs silently (spaces, dtypes, seeding, returned "
                             "types).")


def check_gymnasium(env_id: str, **kwargs: Any) -> None:
    """Run Gymnasium's ``check_env`` (render modes included) on ``env_id``; warnings fail."""
    from gymnasium.utils.env_checker import check_env

    label = _label(env_id, kwargs)
    env = gymnasium.make(env_id, **kwargs)
    gc.collect()  # garbage of earlier code warns now, not inside the capture below
    try:
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            try:
                check_env(env.unwrapped, skip_render_check=False)
            except AssertionError as exc:
                raise AssertionError(f"{label}: gymnasium check_env failed: {exc}") from exc
        _fail_on_warnings(caught, f"{label}: gymnasium check_env")
    finally:
        env.close()


def check_sb3(env_id: str, **kwargs: Any) -> None:
    """Run stable-baselines3's ``check_env`` on ``env_id``; unexpected warnings fail."""
    try:
        from stable_baselines3.common.env_checker import check_env
    except ImportError as exc:
        raise ImportError("check_sb3 needs stable-baselines3: pip install 'evgym[rl]' "
                          "(or pip install stable-baselines3)") from exc
    label = _label(env_id, kwargs)
    env = gymnasium.make(env_id, **kwargs)
    gc.collect()  # garbage of earlier code warns now, not inside the capture below
    try:
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            try:
                check_env(env.unwrapped, warn=True)
            except AssertionError as exc:
                raise AssertionError(f"{label}: stable-baselines3 check_env failed: {exc}"
                                     ) from exc
        _fail_on_warnings(caught, f"{label}: stable-baselines3 check_env",
                          SB3_ALLOWED_WARNINGS)
    finally:
        env.close()


def _rollout(env, seed: int, actions: list, reset_seed_each: bool = False) -> list[tuple]:
    """Transitions of ``env`` reset with ``seed`` under ``actions`` (reset on episode end)."""
    out = []
    obs, info = env.reset(seed=seed)
    out.append((obs, 0.0, False, False, info))
    for a in actions:
        step = env.step(a)
        out.append(step)
        if step[2] or step[3]:
            obs, info = env.reset()
            out.append((obs, 0.0, False, False, info))
    return out


def _actions(space: gymnasium.Space, seed: int, n: int) -> list:
    space = _copy_space(space)
    space.seed(seed)
    return [space.sample() for _ in range(n)]


def _copy_space(space):
    import copy

    return copy.deepcopy(space)


def check_determinism(env_id: str, seed: int = 0, n_steps: int = 200, **kwargs: Any) -> None:
    """Two envs, same seed, same seeded random actions: every transition equal exactly."""
    label = _label(env_id, kwargs)
    env1 = gymnasium.make(env_id, **kwargs)
    env2 = gymnasium.make(env_id, **kwargs)
    try:
        actions = _actions(env1.action_space, seed, n_steps)
        r1 = _rollout(env1, seed, actions)
        r2 = _rollout(env2, seed, actions)
        if len(r1) != len(r2):
            raise AssertionError(f"{label}: same-seed rollouts had different episode ends "
                                 f"({len(r1)} vs {len(r2)} transitions incl. resets)")
        hint = ("Draw every random number from self.np_random (seeded by "
                "super().reset(seed=seed)), keep no state in module globals or class "
                "attributes shared between instances, and avoid set-iteration order.")
        for t, (a, b) in enumerate(zip(r1, r2, strict=True)):
            _assert_same_transition(f"{label}: same-seed rollouts differ", t, env1, a, b, hint)
            _assert_in_space(label, t, env1, a[0])
    finally:
        env1.close()
        env2.close()


def _assert_in_space(label: str, step: int, env, obs) -> None:
    """Every observation of a rollout lies in the observation space (the Gymnasium
    checker looks at the first few steps only)."""
    space = env.observation_space
    if space.contains(obs):
        return
    where = ""
    if isinstance(space, gymnasium.spaces.Box):
        o = np.asarray(obs, dtype=np.float64).reshape(space.shape)
        bad = np.flatnonzero(~((o >= space.low) & (o <= space.high)) | ~np.isfinite(o))
        if bad.size:
            i = int(bad[0])
            where = (f": feature {i}{_obs_name(env, i)} = {float(o.flat[i])!r} outside "
                     f"[{space.low.flat[i]}, {space.high.flat[i]}]")
    raise AssertionError(f"{label}: the observation at transition {step} (resets included) "
                         f"is not in the observation space{where}. Clip the feature into its "
                         "bounds, widen the bounds, or fix the value that escapes them.")


def check_pickle(env_id: str, seed: int = 0, n_steps: int = 100, **kwargs: Any) -> None:
    """Pickle the env halfway through an episode; the copy must continue identically."""
    label = _label(env_id, kwargs)
    env = gymnasium.make(env_id, **kwargs)
    try:
        actions = _actions(env.action_space, seed, n_steps)
        half = n_steps // 2
        env.reset(seed=seed)
        for a in actions[:half]:
            _, _, term, trunc, _ = env.step(a)
            if term or trunc:
                env.reset()
        try:
            clone = pickle.loads(pickle.dumps(env))
        except Exception as exc:
            raise AssertionError(f"{label}: the env cannot be pickled mid-episode ({exc!r}). "
                                 "Keep only picklable state on the env (no open figures, "
                                 "files, lambdas or generators of code); rebuild caches "
                                 "lazily.") from exc
        hint = ("The pickled copy lost or shared state: everything that affects later "
                "steps (RNG, episode index, physics state) must be pickled, and nothing "
                "may be shared between the copy and the original.")
        for t, a in enumerate(actions[half:], start=half):
            s1, s2 = env.step(a), clone.step(a)
            _assert_same_transition(f"{label}: pickled copy diverges", t, env, s1, s2, hint)
            if s1[2] or s1[3]:
                o1, i1 = env.reset()
                o2, i2 = clone.reset()
                _assert_same_transition(f"{label}: pickled copy resets differently", t, env,
                                        (o1, 0, False, False, i1), (o2, 0, False, False, i2),
                                        hint)
        clone.close()
    finally:
        env.close()


def _vector_info_at(infos: dict, i: int) -> dict:
    """Env ``i``'s entries of a vector info dict (keys whose ``_key`` mask is set)."""
    out = {}
    for key, value in infos.items():
        if key.startswith("_"):
            continue
        mask = infos.get(f"_{key}")
        if mask is not None and not mask[i]:
            continue
        out[key] = _vector_info_at(value, i) if isinstance(value, dict) else value[i]
    return out


def _info_equal_where_present(single: dict, vec: dict, path="info") -> str | None:
    """Compare every key the vector info has for this env against the single env's."""
    for key, v in vec.items():
        if key not in single:
            return f"{path}[{key!r}] is in the vector info but not the single env's"
        s = single[key]
        if isinstance(v, dict):
            d = _info_equal_where_present(s, v, f"{path}[{key!r}]")
        else:
            d = None if (s == v or (isinstance(s, float) and np.isnan(s) and np.isnan(v))) \
                else f"{path}[{key!r}]: single {s!r} vs vector {v!r}"
        if d:
            return d
    missing = sorted(set(single) - set(vec))
    if missing:
        return f"{path}: keys {missing} of the single env are missing from the vector info"
    return None


def check_vector_matches_single(env_id: str, num_envs: int = 4, seed: int = 0,
                                n_steps: int = 200, **kwargs: Any) -> None:
    """The ``vector_entry_point`` env equals ``num_envs`` single envs seeded ``seed + i``.

    Single env ``i`` is reset with ``seed + i`` and, after each episode end, reset
    without a seed on the next step (Gymnasium's next-step autoreset). Observations,
    rewards, terminated, truncated and info must match exactly at every step.
    """
    from gymnasium.vector import AutoresetMode

    label = _label(env_id, {"num_envs": num_envs, **kwargs})
    if gymnasium.spec(env_id).vector_entry_point is None:
        raise AssertionError(f"{label}: no vector_entry_point is registered, so there is no "
                             "native vector env to compare; register one "
                             "(gymnasium.register(..., vector_entry_point=...)) or skip this "
                             "check (check_all(..., vector=False))")
    venv = gymnasium.make_vec(env_id, num_envs=num_envs,
                              vectorization_mode="vector_entry_point", **kwargs)
    singles = [gymnasium.make(env_id, **kwargs) for _ in range(num_envs)]
    hint = ("The vector env must run the same per-env computation as the single env: seed "
            "env i with seed + i, draw resets from each env's own generator, and keep the "
            "batched physics free of cross-env terms (sums, sorts, shared RNG).")
    try:
        mode = venv.metadata.get("autoreset_mode")
        if mode != AutoresetMode.NEXT_STEP:
            raise AssertionError(f"{label}: metadata['autoreset_mode'] is {mode!r}; this check "
                                 "expects AutoresetMode.NEXT_STEP")
        if venv.single_observation_space != singles[0].observation_space:
            raise AssertionError(f"{label}: single_observation_space "
                                 f"{venv.single_observation_space} differs from the single env's "
                                 f"{singles[0].observation_space}")
        if venv.single_action_space != singles[0].action_space:
            raise AssertionError(f"{label}: single_action_space {venv.single_action_space} "
                                 f"differs from the single env's {singles[0].action_space}")
        vobs, vinfo = venv.reset(seed=seed)
        done = np.zeros(num_envs, dtype=bool)
        for i, env in enumerate(singles):
            obs, info = env.reset(seed=seed + i)
            _check_env_i(label, 0, i, env, (obs, 0.0, False, False, info),
                         (vobs[i], 0.0, False, False, _vector_info_at(vinfo, i)), hint)
        space = _copy_space(venv.action_space)
        space.seed(seed)
        n_resets = 0
        for t in range(1, n_steps + 1):
            actions = space.sample()
            vobs, vrew, vterm, vtrunc, vinfo = venv.step(actions)
            for i, env in enumerate(singles):
                if done[i]:
                    obs, info = env.reset()
                    single = (obs, 0.0, False, False, info)
                    n_resets += 1
                else:
                    single = env.step(actions[i])
                vec = (vobs[i], float(vrew[i]), bool(vterm[i]), bool(vtrunc[i]),
                       _vector_info_at(vinfo, i))
                _check_env_i(label, t, i, env, single, vec, hint)
                done[i] = single[2] or single[3]
    finally:
        venv.close()
        for env in singles:
            env.close()


def _check_env_i(label, t, i, env, single, vec, hint) -> None:
    _assert_same_transition(f"{label}: env {i} differs from its single env", t, env,
                            single[:4] + (None,), vec[:4] + (None,), hint, compare_info=False)
    d = _info_equal_where_present(single[4], vec[4])
    if d:
        raise AssertionError(f"{label}: env {i} differs from its single env: step {t}: {d}. "
                             f"{hint}")


def check_all(env_id: str, *, sb3: bool = True, vector: bool = True, **kwargs: Any) -> None:
    """Every check above on one env variant (``sb3=False`` skips the SB3 checker,
    ``vector=False`` the native vector env's, for an env registered without one)."""
    check_gymnasium(env_id, **kwargs)
    if sb3:
        check_sb3(env_id, **kwargs)
    check_determinism(env_id, **kwargs)
    check_pickle(env_id, **kwargs)
    if vector:
        check_vector_matches_single(env_id, **kwargs)
