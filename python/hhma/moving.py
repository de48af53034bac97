"""The moving subtask pi^M as gymnasium environments (see hhma/__init__.py)."""

from __future__ import annotations

from typing import Any, NamedTuple

import gymnasium as gym
import numpy as np
from gymnasium.vector import AutoresetMode, VectorEnv

from hhma import _hhma


class Contract(NamedTuple):
    """What a policy file must take and give, from the Rust contract."""

    obs_dim: int
    action_low: np.ndarray
    action_high: np.ndarray
    obs_fields: tuple[str, ...]
    action_fields: tuple[str, ...]


def contract(role: str = "moving") -> Contract:
    """The contract of ``role`` (moving, estimating or planning): widths,
    action bounds (physical units) and field names."""
    obs_dim, low, high, obs_layout, act_layout = _hhma.contract(role)
    return Contract(
        obs_dim,
        np.asarray(low, dtype=np.float32),
        np.asarray(high, dtype=np.float32),
        tuple(obs_layout.split(",")),
        tuple(act_layout.split(",")),
    )


_C = contract()
_OBS_SPACE = gym.spaces.Box(-np.inf, np.inf, shape=(_C.obs_dim,), dtype=np.float32)
_ACT_SPACE = gym.spaces.Box(_C.action_low, _C.action_high, dtype=np.float32)


def action_array(value: Any, shape: tuple[int, ...], c: Contract = _C) -> np.ndarray:
    """``value`` as a C-contiguous float32 array of ``shape``, or a ValueError
    naming the expected shape (NaN and out-of-bounds values pass: the Rust
    guard replaces them by the brake and counts them)."""
    if (
        type(value) is np.ndarray
        and value.dtype == np.float32
        and value.shape == shape
        and value.flags.c_contiguous
    ):
        return value
    a = np.asarray(value)
    if a.shape != shape:
        raise ValueError(
            f"action must have shape {shape} (fields {', '.join(c.action_fields)}), got {a.shape}"
        )
    if not (np.issubdtype(a.dtype, np.floating) or np.issubdtype(a.dtype, np.integer)):
        raise ValueError(f"action must be a float array of shape {shape}, got dtype {a.dtype}")
    return np.ascontiguousarray(a, dtype=np.float32)


class MovingEnv(gym.Env):
    """One UUV chasing one target point: ``hhma train moving``'s environment.

    Observation (9, float32): pitch, body velocities u v w q r, and the vector to
    the target point in the UUV's heading frame (ahead, left, up). Action (5,
    float32): body accelerations in the contract's bounds (physical units). The
    reward is the trainer's (Eq. 10), an episode ends when the UUV is within 1 m
    (``terminated``, ``info["is_success"]``) or after 400 steps (``truncated``).
    ``reset(seed=s)`` gives the episodes of ``hhma train moving --seed s``'s first
    training environment. An action the contract refuses (NaN, infinite, out of
    bounds) is replaced by the brake, as on the vehicles, and counted in
    ``info["fallbacks"]``.
    """

    metadata = {"render_modes": []}

    def __init__(self, seed: int = 0):
        self.observation_space = _OBS_SPACE
        self.action_space = _ACT_SPACE
        self._core = _hhma.MovingVec(1, seed)
        self._fallbacks = 0
        # The core starts the next episode as soon as one ends (it serves the
        # vector env too); then reset() only has to hand that episode out.
        self._next_started = True

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        self._fallbacks = 0
        if seed is not None:
            obs = self._core.reset(seed)
        elif self._next_started:
            obs = self._core.observe()
        else:
            obs = self._core.reset(None)
        self._next_started = False
        return obs[0], {}

    def step(self, action):
        a = action_array(action, (_C.action_low.size,))[None, :]
        obs, reward, term, trunc, reached, _, n_refused, finals = self._core.step(a)
        self._fallbacks += n_refused
        info = {"is_success": bool(reached[0]), "fallbacks": self._fallbacks}
        self._next_started = bool(finals)
        out = finals[0][1] if finals else obs[0]
        return out, float(reward[0]), bool(term[0]), bool(trunc[0]), info


class MovingVecEnv(VectorEnv):
    """``num_envs`` moving environments stepped in Rust, one call per step.

    Environment i of ``seed`` is ``hhma train moving --seed seed``'s training
    environment i. Autoreset is gymnasium's same-step mode: a finished
    environment's next episode starts at once, its last observation is in
    ``infos["final_obs"]``.
    """

    metadata = {"autoreset_mode": AutoresetMode.SAME_STEP}

    def __init__(self, num_envs: int = 16, seed: int = 0):
        self.num_envs = num_envs
        self._core = _hhma.MovingVec(num_envs, seed)
        self.single_observation_space = _OBS_SPACE
        self.single_action_space = _ACT_SPACE
        self.observation_space = gym.vector.utils.batch_space(_OBS_SPACE, num_envs)
        self.action_space = gym.vector.utils.batch_space(_ACT_SPACE, num_envs)
        self.fallbacks = 0
        self._everyone = np.ones(num_envs, dtype=bool)

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        self.fallbacks = 0
        return self._core.reset(seed), {}

    def step(self, actions):
        a = action_array(actions, (self.num_envs, _C.action_low.size))
        obs, reward, term, trunc, reached, refused, n_refused, ended = self._core.step(a)
        infos = {
            "is_success": reached,
            "_is_success": self._everyone,
            "fallback": refused,
            "_fallback": self._everyone,
        }
        self.fallbacks += n_refused
        if ended:
            finals = np.full(self.num_envs, None, dtype=object)
            for i, last in ended:
                finals[i] = last
            infos["final_obs"] = finals
            infos["_final_obs"] = term | trunc
        return obs, reward, term, trunc, infos

    def rust_rollout_rate(self, steps: int) -> float:
        """Env steps per second of the same environments stepped in a Rust loop
        (random actions, no Python): the reference the batched rate is
        compared with. Advances the environments."""
        return self._core.rust_rollout_rate(steps)
