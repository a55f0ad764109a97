"""One agent shape for every controller: rule-based, ECMS, DP replay, SB3 policies.

An agent is bound to the env it acts in (as an SB3 model is), so that a rule that
needs the physics state (a supervisor, ECMS) can read it from the env's batched
core instead of from the flat observation::

    agent = make_agent("rule-based", env)   # env = gymnasium.make("evgym/VoltPHEV-v0", ...)
    agent.reset(seed=0)
    obs, info = env.reset(seed=0)
    while True:
        obs, reward, terminated, truncated, info = env.step(agent.act(obs, info))
        if terminated or truncated:
            break

- ``reset(seed)`` is called once per episode, before the env's reset, so an
  agent that plans (DP) can plan for the episode the env is about to run;
  ``seed`` makes any randomness of the agent reproducible.
- ``act(obs, info)`` returns an action in ``env.action_space``.
- ``action_mode`` (class attribute) is the env ``action_mode`` the agent needs;
  ``vehicles`` lists the vehicle kinds it supports ("bev", "volt").

Agents register themselves by name with :func:`register_agent`, so the evaluation
harness and the CLI can build any of them from a string ("rule-based", "ecms",
"dp", "ppo:PATH", ...). A name may carry an argument after a colon (a model
path, a DP grid preset) where its registration names one (``argument``); the
factory receives it as ``arg``. An argument given to an agent that takes none is
an error, not ignored.

An installed package contributes agents without an import through the entry-point
group ``evgym.agents`` (as Gymnasium's ``gymnasium.envs`` plugins do), in its
``pyproject.toml``::

    [project.entry-points."evgym.agents"]
    soc-band = "my_agents:SocBand"
"""

from __future__ import annotations

import difflib
from abc import ABC, abstractmethod
from collections.abc import Callable
from typing import Any, ClassVar

import numpy as np

from evgym.vehicles.bev import BEVParams
from evgym.vehicles.kind import vehicle_kind
from evgym.vehicles.volt import VoltParams


class Agent(ABC):
    """Base class: subclasses set ``name``/``action_mode``/``vehicles`` and ``act``."""

    name: ClassVar[str] = "agent"
    action_mode: ClassVar[str | None] = None  # None: the env's default
    vehicles: ClassVar[tuple[str, ...]] = ("bev", "volt")

    def __init__(self, env, **kwargs: Any):
        self.env = env
        self.options = kwargs
        self.rng = np.random.default_rng()

    @property
    def core(self):
        """The env's batched episode core (physics state, current demand, params)."""
        return self.env.unwrapped.core

    def reset(self, seed: int | None = None) -> None:
        self.rng = np.random.default_rng(seed)

    @abstractmethod
    def act(self, obs: np.ndarray, info: dict):
        """The action for ``obs`` (in the env's action space); ``info`` is the env's."""


AgentFactory = Callable[..., Agent]
# name -> (factory, action mode, vehicle kinds, what a spec's argument is: None for none)
_REGISTRY: dict[str, tuple[AgentFactory, str | None, tuple[str, ...], str | None]] = {}


_UNSET: Any = object()


def register_agent(name: str, factory: AgentFactory, *, action_mode: str | None = _UNSET,
                   vehicles: tuple[str, ...] = _UNSET,
                   argument: str | None = None, replace: bool = False) -> None:
    """Make ``make_agent(name, env)`` build ``factory(env, **kwargs)``, and
    ``make_agent("name:ARG", env)`` build ``factory(env, arg="ARG", **kwargs)``.

    ``action_mode`` and ``vehicles`` default to the factory's class attributes when it
    is an :class:`Agent` subclass (else: the env's default action mode, both kinds).

    Names are case-insensitive (stored lower-case, as specs are looked up); they may
    not contain ``:`` (it starts a spec's argument) or ``,`` (it separates the specs
    of a list on the command line). ``argument`` says what the argument after the
    colon is (e.g. ``"PATH"``, for error messages); None (default): the agent
    takes none, and a spec that gives one is rejected. A name already registered
    (a built-in such as ``dp`` included) is refused unless ``replace=True``.
    """
    key = str(name).strip().lower()
    if not key or ":" in key or "," in key:
        raise ValueError(f"agent name must be non-empty without ':' or ',', got {name!r}")
    if getattr(factory, "__module__", None) not in BUILTIN_AGENT_MODULES:
        _load_builtin_agents(plugins=False)  # a built-in's name is taken before a user's
    if key in _REGISTRY and not replace:
        raise ValueError(f"agent {key!r} is already registered "
                         f"({_REGISTRY[key][0]!r}); pick another name, or pass "
                         f"replace=True to replace it")
    is_agent = isinstance(factory, type) and issubclass(factory, Agent)
    if action_mode is _UNSET:
        action_mode = factory.action_mode if is_agent else None
    if vehicles is _UNSET:
        vehicles = tuple(factory.vehicles) if is_agent else ("bev", "volt")
    _REGISTRY[key] = (factory, action_mode, tuple(vehicles), argument)


def _split(spec: str) -> tuple[str, str | None]:
    name, _, arg = spec.partition(":")
    return name.strip().lower(), (arg or None)


def agent_info(spec: str) -> tuple[str, str | None, tuple[str, ...]]:
    """(name, action_mode, vehicles) of a registered agent spec; clear error otherwise."""
    _load_builtin_agents()
    name, _ = _split(spec)
    if name not in _REGISTRY:
        close = difflib.get_close_matches(name, list(_REGISTRY), n=1)
        hint = f"; did you mean '{close[0]}'?" if close else ""
        raise ValueError(f"unknown agent '{spec}'{hint} (known: {', '.join(sorted(_REGISTRY))})")
    _, mode, vehicles, argument = _REGISTRY[name]
    if _split(spec)[1] is not None and argument is None:
        raise ValueError(f"agent '{name}' takes no argument after ':', got '{spec}' "
                         f"(use '{name}')")
    return name, mode, vehicles


def make_agent(spec: str, env, **kwargs: Any) -> Agent:
    """Build a registered agent for ``env`` from ``spec`` ("name" or "name:arg")."""
    name, _, vehicles = agent_info(spec)
    kind = _env_vehicle_kind(env)
    if kind is not None and kind not in vehicles:
        raise ValueError(f"agent '{spec}' does not drive a {kind.upper()} env (it supports: "
                         f"{', '.join(vehicles)})")
    _, arg = _split(spec)
    factory = _REGISTRY[name][0]
    return factory(env, arg=arg, **kwargs) if arg is not None else factory(env, **kwargs)


def _env_vehicle_kind(env) -> str | None:
    """"volt" or "bev" for an evgym env (its core's vehicle parameters); None when the
    env does not say (a user's env, or parameters that are not an evgym vehicle's:
    the agent is trusted to fit it)."""
    params = getattr(getattr(getattr(env, "unwrapped", env), "core", None), "params", None)
    if not isinstance(params, (BEVParams, VoltParams)):
        return None
    return vehicle_kind(params)


def registered_agents() -> list[str]:
    _load_builtin_agents()
    return sorted(_REGISTRY)


BUILTIN_AGENT_MODULES = ("evgym.agents.rule_agents", "evgym.agents.ecms", "evgym.agents.dp",
                         "evgym.agents.sb3_agents")


#: Entry-point group through which an installed package contributes agents: each
#: entry point is ``NAME = "module:Factory"`` (an :class:`Agent` subclass or a
#: factory ``f(env, **kwargs)``), registered under NAME the first time an agent name
#: is looked up, so ``evgym evaluate --agents NAME`` finds it without an import.
AGENT_ENTRY_POINT_GROUP = "evgym.agents"
_plugins_loaded = False


def _load_builtin_agents(plugins: bool = True) -> None:
    """Import the modules that register the built-in agents, then (``plugins``) the
    installed packages' agents (entry-point group ``evgym.agents``); idempotent."""
    import importlib

    for module in BUILTIN_AGENT_MODULES:
        try:
            importlib.import_module(module)
        except ModuleNotFoundError as exc:  # optional pieces (e.g. SB3 not installed)
            if exc.name not in (module, "stable_baselines3", "torch"):
                raise
    if plugins:
        _load_plugin_agents()


def _load_plugin_agents() -> None:
    """Register the agents of the ``evgym.agents`` entry points (once per process).

    A plugin that fails to load is reported with a warning naming its entry point
    and left out; it does not break the built-in agents or other plugins. A plugin
    whose module registers its name itself (``register_agent`` at import) is fine.
    """
    global _plugins_loaded
    if _plugins_loaded:
        return
    _plugins_loaded = True
    import warnings
    from importlib.metadata import entry_points

    for ep in entry_points(group=AGENT_ENTRY_POINT_GROUP):
        where = f"entry point {ep.name} = {ep.value!r} (group {AGENT_ENTRY_POINT_GROUP!r})"
        key = ep.name.strip().lower()
        taken = key in _REGISTRY
        try:
            factory = ep.load()
        except Exception as exc:  # a broken plugin: say which, keep the others
            warnings.warn(f"evgym: could not load agent plugin {where}: "
                          f"{type(exc).__name__}: {exc}", stacklevel=2)
            continue
        if key in _REGISTRY and (not taken or _REGISTRY[key][0] is factory):
            continue  # its module registers the name itself (imported now or before)
        if not callable(factory):
            warnings.warn(f"evgym: agent plugin {where} is {factory!r}, not an Agent class "
                          "or a factory; left out", stacklevel=2)
            continue
        try:
            register_agent(ep.name, factory)
        except ValueError as exc:  # a taken name or an invalid one
            warnings.warn(f"evgym: agent plugin {where} left out: {exc}", stacklevel=2)
