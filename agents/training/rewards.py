"""Training rewards rebuilt from the env's infos (:class:`SocDenseReward`,
:class:`SocCostateReward`).

A reward transform is called by :class:`evgym.sb3_vec.SB3VecEnv` after each
step, as ``f(reward, infos, terminated, truncated, reset_infos) -> reward``, and
``f.reset(reset_infos)`` after each reset; ``f.info_keys`` names the infos it
reads. :func:`reward_transform` builds the one a config's ``reward`` names.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np

from evgym.config import ConfigError

REWARDS = ("env", "soc-dense", "soc-costate")


class SocDenseReward:
    """Volt training reward with the SOC correction spread over the episode.

    The env's reward charges battery energy at 1 J per J each step and adds the
    fuel equivalent of the SOC deficit (``1/cs_efficiency - 1`` per J) only on the
    last step, which a discounted learner (gamma 0.99: a horizon of ~100 steps)
    hardly sees. This transform replaces the ``battery`` and ``soc_correction``
    terms by ``-(soc_before - soc_after) x E_nom / cs_efficiency`` every step.
    Summed over an episode that is ``-(fuel + (soc_0 - soc_end) E_nom / eff)``
    plus penalties: minus the SAE J1711-style SOC-corrected fuel the harness
    reports (an ECMS-like equivalence factor ``1 / cs_efficiency``).

    Used as ``SB3VecEnv(..., reward_transform=SocDenseReward(core))``, which must
    pass the ``soc`` and ``rewards`` infos (``info_keys``). It lives inside the
    adapter, not as a VecEnvWrapper, so that training and evaluation envs keep
    the same wrapper chain (SB3 syncs VecNormalize statistics along it).
    """

    info_keys = ("soc", "rewards")

    def __init__(self, core):
        if not hasattr(core, "batt_nominal_energy_j") or not hasattr(core, "cs_efficiency"):
            raise ConfigError("rewards 'soc-dense' and 'soc-costate' are for the Volt PHEV env "
                              "(they need the battery's nominal energy and the CS efficiency)")
        from evgym.envs.bev_env import ENERGY_UNIT_J

        self.scale = core.batt_nominal_energy_j / core.cs_efficiency / ENERGY_UNIT_J
        self.prev_soc = np.zeros(core.num_envs)

    def reset(self, reset_infos: Sequence[Mapping]) -> None:
        self.prev_soc = np.array([float(info["soc"]) for info in reset_infos])

    def value(self, soc: float) -> float:
        """Reward units the battery holds at ``soc`` (the step reward adds its change)."""
        return soc * self.scale

    def __call__(self, reward: np.ndarray, infos: Sequence[Mapping], terminated: np.ndarray,
                 truncated: np.ndarray, reset_infos: Sequence[Mapping]) -> np.ndarray:
        dones = terminated | truncated
        out = np.zeros(len(infos), dtype=np.float32)
        for i, info in enumerate(infos):
            terms = info["rewards"]
            soc = float(info["soc"])
            out[i] = (terms["fuel"] + terms["switch"] + terms["unmet"]
                      + self.value(soc) - self.value(float(self.prev_soc[i])))
            self.prev_soc[i] = float(reset_infos[i]["soc"]) if dones[i] else soc
        return out


class SocCostateReward(SocDenseReward):
    """``soc-dense`` with the SOC priced as the Volt DP prices the end of a trip.

    The J1711 price of ``soc-dense`` (``1 / cs_efficiency``, 0.30) is below the
    marginal engine-to-battery efficiency of the Volt's good operating points, so a
    policy that sets the engine power itself (``"mode+power"``, ``"control"``)
    earns reward by charging: measured, a DP-imitating PPO policy ran HWFET up to
    SOC 0.40 within 400 k steps. Here the battery at SOC ``s`` is worth
    ``lambda x (s - target) x (1 + band)`` below the target and ``x (1 - band)``
    above it, where ``lambda`` is the DP's costate (marginal fuel per unit SOC of
    ``evgym.agents.dp.dp_volt_cs``, warm, charge sustaining, at the env's ambient
    temperature) averaged over the training cycles, and ``band`` the DP's own
    ``COSTATE_BAND`` (0.25): the terminal cost the DP optimises, spread over the
    trip as the SOC changes. Summed over an episode the reward is ``-(fuel + switch
    + unmet penalties) + V(soc_end) - V(soc_0)`` in reward units. Solving the DP
    takes about 40 s per WLTC 3b.
    """

    def __init__(self, core):
        super().__init__(core)
        from evgym.agents.dp import COSTATE_BAND, dp_volt_cs
        from evgym.envs.bev_env import ENERGY_UNIT_J

        lo, hi = core.ambient_c if core.ambient_c is not None else (None, None)
        if lo is None or lo != hi:
            raise ConfigError("reward 'soc-costate' solves the DP at one ambient temperature: "
                              f"env_kwargs.ambient_c must be a number, got {core.ambient_c}")
        lams = [dp_volt_cs(core.params, c, ambient_c=lo).costate_g_per_soc
                for c in core.cycles]
        if any(lam is None for lam in lams):
            raise ConfigError("reward 'soc-costate': the DP found no costate on "
                              f"{[c.name for c in core.cycles]}")
        self.costate_g_per_soc = float(np.mean(lams))
        self.band = float(COSTATE_BAND)
        self.target = float(core.target_soc)
        self.per_soc = self.costate_g_per_soc * core.fuel_lhv_j_per_g / ENERGY_UNIT_J

    def value(self, soc: float) -> float:
        d = soc - self.target
        return self.per_soc * d * ((1.0 + self.band) if d < 0.0 else (1.0 - self.band))



def reward_transform(reward: str, core):
    """The transform of training reward ``reward`` (one of :data:`REWARDS`) for the
    vector env ``core``; ``None`` for the env's own reward."""
    if reward == "env":
        return None
    if reward == "soc-dense":
        return SocDenseReward(core)
    if reward == "soc-costate":
        return SocCostateReward(core)
    raise ConfigError(f"reward must be one of {', '.join(REWARDS)}, got {reward!r}")
