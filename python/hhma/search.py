"""The search task pi^E / pi^P as a PettingZoo environment (see hhma/__init__.py).

Within one tick the USV asks pi^E, blends its answer into the estimate (Eq. 11)
and only then asks pi^P, whose observation holds that blended estimate. The
decisions are therefore sequential, not simultaneous: ``SearchEnv`` is an
AEC environment (PettingZoo's API for turn order), whose agent order is the
tick's own. ``search_parallel_env`` gives the same environment through
PettingZoo's turn-based parallel wrapper, for code that wants the parallel
API: one agent acts per step (``infos[agent]["active_agent"]``) and the
other's action is ignored. A simultaneous step cannot exist here: pi^P's
observation depends on pi^E's action of the same tick.
"""

from __future__ import annotations

import functools
import os
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
from pettingzoo import AECEnv
from pettingzoo.utils.conversions import turn_based_aec_to_parallel

from hhma import _hhma
from hhma.moving import Contract, action_array, contract


def _use_onnxruntime_from_python() -> None:
    """Points the Rust runtime at the ONNX Runtime library of the Python
    ``onnxruntime`` package (the one ``scripts/setup-python.sh`` installs)
    unless ORT_DYLIB_PATH already names one."""
    if os.environ.get("ORT_DYLIB_PATH"):
        return
    try:
        import onnxruntime
    except ImportError:
        return  # the Rust side looks for a .venv itself and names what is missing
    capi = Path(onnxruntime.__file__).parent / "capi"
    libs = sorted(capi.glob("libonnxruntime.so.*"))
    if libs:
        os.environ["ORT_DYLIB_PATH"] = str(libs[-1])


def _setting(value: Any) -> str:
    """A ``set`` value as the CLI's ``--set KEY=VALUE`` would spell it."""
    if isinstance(value, bool):
        return "true" if value else "false"
    return str(value)


def _setup(config, links, set, moving_policy, preset) -> Any:
    """The scenario, UUV driver and reward preset every episode shares (the
    native ``Setup``; errors are the CLI's lines), with ONNX Runtime located."""
    _use_onnxruntime_from_python()
    settings = [(k, _setting(v)) for k, v in (set or {}).items()]
    policy = None if moving_policy is None else os.fspath(moving_policy)
    return _hhma.Setup(os.fspath(config), links, settings, policy, preset)


def _agents(formations: int) -> list[str]:
    """Every agent, in the order a tick asks them."""
    return [agent_name(role, f) for f in range(formations) for role in ("estimating", "planning")]


def agent_name(role: str, formation: int) -> str:
    """The agent deciding for ``role`` in ``formation``: the role's name for
    formation 0, ``role_f`` for formation f >= 1."""
    return role if formation == 0 else f"{role}_{formation}"


class SearchEnv(AECEnv):
    """The search mission with the USVs' pi^E and pi^P decisions left to you.

    The mission is the deployed one, in Rust: every USV computer with the
    ``rl`` planner, every UUV on the moving policy, the links of the scenario.
    Each tick, formation by formation, ``estimating`` (31 floats: per UUV its
    pose and sonar signal, then the previous estimate; formation frame) answers
    ``[x, y, z, r, lambda]`` and then ``planning`` (34 floats: per UUV pose and
    velocity, then the blended estimate) answers one point per UUV. Formation f
    >= 1 has the agents ``estimating_f`` and ``planning_f``. The rewards are the
    trainer's (Eq. 13 and 15 with ``preset``'s terms), paid when a tick
    completes; the episode terminates when the target is found and truncates at
    ``mission.max_time``. ``state()`` is the centralised critic's 49-float input
    for the decision waiting. ``reset(seed=s)`` plays the world of ``hhma
    episode --planner rl --seed s``; with the shipped policies' answers it is
    that episode, digest for digest.

    ``config``/``links``/``set`` are ``hhma episode``'s ``--config``, ``--links``
    and ``--set KEY=VALUE`` (e.g. ``set={"mission.max_time": 300}``); paths are
    relative to the working directory, as for the CLI. A refused action (NaN,
    infinite, out of bounds) gets the planner's safe default, as on the
    vehicles, and is counted in ``infos[agent]["fallbacks"]`` at the end.
    """

    metadata = {"name": "hhma_search_v0", "render_modes": [], "is_parallelizable": False}

    def __init__(
        self,
        config: str | os.PathLike = "configs/paper.toml",
        links: str | None = None,
        set: dict[str, Any] | None = None,
        moving_policy: str | os.PathLike | None = "models/moving.onnx",
        preset: str = "default",
        seed: int = 0,
    ):
        super().__init__()
        setup = _setup(config, links, set, moving_policy, preset)
        self._core = _hhma.SearchCore(setup, seed)
        self.possible_agents = _agents(setup.formations)
        self._roles = {a: a.split("_")[0] for a in self.possible_agents}
        self.state_space = gym.spaces.Box(
            -np.inf, np.inf, shape=(_hhma.CRITIC_DIM,), dtype=np.float32
        )
        self._state = np.zeros(_hhma.CRITIC_DIM, dtype=np.float32)

    @functools.cache
    def observation_space(self, agent: str) -> gym.spaces.Box:
        c = _contract(self._roles[agent])
        return gym.spaces.Box(-np.inf, np.inf, shape=(c.obs_dim,), dtype=np.float32)

    @functools.cache
    def action_space(self, agent: str) -> gym.spaces.Box:
        c = _contract(self._roles[agent])
        return gym.spaces.Box(c.action_low, c.action_high, dtype=np.float32)

    def reset(self, seed: int | None = None, options: dict | None = None) -> None:
        self.agents = self.possible_agents[:]
        self.rewards = dict.fromkeys(self.agents, 0.0)
        self._cumulative_rewards = dict.fromkeys(self.agents, 0.0)
        self.terminations = dict.fromkeys(self.agents, False)
        self.truncations = dict.fromkeys(self.agents, False)
        self.infos = {a: {} for a in self.agents}
        self._obs = {a: np.zeros(self.observation_space(a).shape, np.float32) for a in self.agents}
        self._take(self._core.reset(seed))

    def _take(self, turn) -> None:
        role, formation, obs, state = turn
        self.agent_selection = agent_name(role, formation)
        self._obs[self.agent_selection] = obs
        self._state = state

    def observe(self, agent: str) -> np.ndarray:
        return self._obs[agent]

    def state(self) -> np.ndarray:
        return self._state

    def step(self, action) -> None:
        agent = self.agent_selection
        if self.terminations[agent] or self.truncations[agent]:
            self._was_dead_step(action)
            return
        c = _contract(self._roles[agent])
        a = action_array(action, (c.action_low.size,), c)
        tick, end, turn = self._core.answer(a)
        self._cumulative_rewards[agent] = 0.0
        self.rewards = dict.fromkeys(self.agents, 0.0)
        for f, (r_e, r_p) in enumerate(tick or []):
            self.rewards[agent_name("estimating", f)] = r_e
            self.rewards[agent_name("planning", f)] = r_p
        if end is not None:
            won = end["success"]
            for a in self.agents:
                self.terminations[a] = won
                self.truncations[a] = not won
                self.infos[a] = dict(end)
        else:
            self._take(turn)
        self._accumulate_rewards()

    def close(self) -> None:
        self._core = None


@functools.cache
def _contract(role: str) -> Contract:
    return contract(role)


class SearchVecEnv:
    """``num_envs`` search missions answered together, for throughput.

    Every tick asks the same decisions in the same order and an episode can
    only end between ticks, so all missions always wait for the same agent:
    ``reset`` and ``step`` return that agent's name, its observations (one row
    per mission) and the critic states; ``step`` takes one action row per
    mission. Mission i's k-th episode after ``reset(seed=s)`` is episode
    ``s + i + k * num_envs`` (``SearchEnv(...).reset(seed=...)`` of that seed);
    a finished mission starts its next episode at once, and its outcome is in
    the ``ended`` dict of that step. The missions' threads run while the others
    are answered, so N missions use the cores. Arguments are ``SearchEnv``'s.
    """

    def __init__(
        self,
        num_envs: int = 8,
        config: str | os.PathLike = "configs/paper.toml",
        links: str | None = None,
        set: dict[str, Any] | None = None,
        moving_policy: str | os.PathLike | None = "models/moving.onnx",
        preset: str = "default",
        seed: int = 0,
    ):
        setup = _setup(config, links, set, moving_policy, preset)
        self._core = _hhma.SearchVec(num_envs, setup, seed)
        self.num_envs = num_envs
        self.possible_agents = _agents(setup.formations)
        self._agent = None

    def action_space(self, agent: str) -> gym.spaces.Box:
        c = _contract(agent.split("_")[0])
        return gym.spaces.Box(c.action_low, c.action_high, dtype=np.float32)

    @property
    def seeds(self) -> list[int]:
        """The episode seed each mission is playing."""
        return self._core.seeds

    def reset(self, seed: int | None = None):
        """Starts every mission; returns (agent, observations, states)."""
        return self._batch(self._core.reset(seed))

    def _batch(self, batch):
        role, formation, obs, state = batch
        self._agent = agent_name(role, formation)
        return self._agent, obs, state

    def step(self, actions):
        """Answers the waiting agent in every mission with ``actions`` (one
        row each). Returns (rewards, ended, agent, observations, states):
        ``rewards`` maps each agent to its reward per mission (all zeros when
        no tick completed), ``ended`` maps a mission index to the outcome of
        the episode it just finished."""
        c = _contract(self._agent.split("_")[0])
        a = action_array(actions, (self.num_envs, c.action_low.size), c)
        tick, ended, batch = self._core.step(a)
        rewards = {agent: np.zeros(self.num_envs) for agent in self.possible_agents}
        if tick is not None:
            r = np.asarray(tick, dtype=np.float64)  # missions x formations x 2
            for f in range(r.shape[1]):
                rewards[agent_name("estimating", f)] = r[:, f, 0]
                rewards[agent_name("planning", f)] = r[:, f, 1]
        return (rewards, dict(ended), *self._batch(batch))


def search_parallel_env(**kwargs) -> Any:
    """``SearchEnv(**kwargs)`` behind PettingZoo's turn-based parallel wrapper:
    the parallel API, one decision per step (see the module docs)."""
    return turn_based_aec_to_parallel(SearchEnv(**kwargs))
