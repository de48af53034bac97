"""Train the moving policy pi^M with Stable-Baselines3 PPO on hhma.MovingEnv,
export it with torch.onnx.export, make it a contract file with
`hhma policy adopt`, and evaluate it with `hhma eval`.

Needs torch and stable-baselines3 (large: torch pulls CUDA wheels), so the test
suite does not run it:

    python -m venv /tmp/sb3 && /tmp/sb3/bin/pip install torch stable-baselines3 onnx onnxscript
    /tmp/sb3/bin/pip install ./python
    /tmp/sb3/bin/python python/examples/sb3_moving.py --steps 300000 --out out/sb3

The policy acts in [-1, 1] (gymnasium's RescaleAction in front of the env), as
SB3 recommends, so the exported network's actions are normalised: `adopt
--action-scale normalised --squash clip` appends the clip and the unscaling
onto the contract's bounds, exactly what SB3's predict() does before acting.
"""

import argparse
import pathlib
import subprocess
import time

import gymnasium as gym
import numpy as np
import torch
from stable_baselines3 import PPO
from stable_baselines3.common.env_util import make_vec_env

import hhma


class Actor(torch.nn.Module):
    """The deterministic actor: observation -> mean action (normalised)."""

    def __init__(self, policy):
        super().__init__()
        self.policy = policy

    def forward(self, observation):
        features = self.policy.extract_features(observation)
        latent_pi = self.policy.mlp_extractor.forward_actor(features)
        return self.policy.action_net(latent_pi)


def normalised_env(rank):
    return gym.wrappers.RescaleAction(hhma.MovingEnv(seed=rank), -1.0, 1.0)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=300_000)
    ap.add_argument("--envs", type=int, default=8)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", type=pathlib.Path, default=pathlib.Path("out/sb3"))
    ap.add_argument("--hhma", default="hhma", help="the hhma binary")
    ap.add_argument("--episodes", type=int, default=100)
    a = ap.parse_args()
    a.out.mkdir(parents=True, exist_ok=True)
    torch.manual_seed(a.seed)

    # make_vec_env resets env i with seed + i: distinct episode streams.
    venv = make_vec_env(lambda: normalised_env(0), n_envs=a.envs, seed=a.seed)
    model = PPO("MlpPolicy", venv, seed=a.seed, n_steps=512, batch_size=256,
                gamma=0.95, learning_rate=3e-4, verbose=0)
    t0 = time.time()
    model.learn(total_timesteps=a.steps)
    minutes = (time.time() - t0) / 60
    print(f"trained {a.steps} steps in {minutes:.1f} min")
    model.save(a.out / "sb3-moving.zip")

    # Reach rate of the trained actor on fresh episodes, in Python.
    env = normalised_env(10_000)
    reached = 0
    for k in range(a.episodes):
        obs, _ = env.reset(seed=10_000 + k)
        while True:
            act, _ = model.predict(obs, deterministic=True)
            obs, _, term, trunc, info = env.step(act)
            if term or trunc:
                reached += int(info["is_success"])
                break
    print(f"reached {reached}/{a.episodes} target points in Python")

    raw = a.out / "sb3-moving-raw.onnx"
    actor = Actor(model.policy).eval()
    torch.onnx.export(actor, torch.zeros(1, hhma.contract().obs_dim), str(raw))
    adopted = a.out / "sb3-moving.onnx"
    subprocess.run([a.hhma, "policy", "adopt", str(raw), "--role", "moving",
                    "--action-scale", "normalised", "--squash", "clip",
                    "--out", str(adopted)], check=True)
    subprocess.run([a.hhma, "eval", "--planner", "rl", "--moving-policy", str(adopted),
                    "--episodes", str(a.episodes), "--out", str(a.out / "eval")],
                   check=True)


if __name__ == "__main__":
    main()
