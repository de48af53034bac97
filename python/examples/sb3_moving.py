"""Train the moving policy pi^M with Stable-Baselines3 PPO on hhma.MovingEnv,
export it with torch.onnx.export, make it a contract file with
`hhma policy adopt`, and evaluate it with `hhma eval`.

Needs torch and stable-baselines3 (large: torch pulls CUDA wheels), so the test
suite does not run it:

    python3 -m venv /tmp/sb3 && /tmp/sb3/bin/pip install torch stable-baselines3 onnx onnxscript ./python
    /tmp/sb3/bin/python python/examples/sb3_moving.py --steps 300000 --out out/sb3

Run it from the checkout's root after `bash scripts/demo.sh`: the hhma binary
is found on PATH or where the scripts built it (`--hhma PATH` names another).

The policy acts in [-1, 1] (gymnasium's RescaleAction in front of the env), as
SB3 recommends, so the exported network's actions are normalised: `adopt
--action-scale normalised --squash clip` appends the clip and the unscaling
onto the contract's bounds, exactly what SB3's predict() does before acting.
"""

import argparse
import os
import pathlib
import shutil
import subprocess
import sys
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


def find_hhma(given):
    """The hhma binary: --hhma, else `hhma` on PATH, else the one the repo's
    scripts built (`$CARGO_TARGET_DIR`, default ~/.cache/hhma-target)."""
    if given:
        found = shutil.which(given)
        if not found:
            sys.exit(f"--hhma {given}: no such executable")
        return found
    targets = [os.environ.get("CARGO_TARGET_DIR"), os.path.expanduser("~/.cache/hhma-target")]
    candidates = [shutil.which("hhma")] + [
        os.path.join(t, profile, "hhma") for t in targets if t for profile in ("release", "debug")
    ]
    for c in candidates:
        if c and os.access(c, os.X_OK):
            return c
    sys.exit("hhma binary not found on PATH nor in $CARGO_TARGET_DIR or ~/.cache/hhma-target: "
             "run `bash scripts/demo.sh` (or `cargo build --locked --bins`) first, or pass --hhma PATH")


def normalised_env(rank):
    return gym.wrappers.RescaleAction(hhma.MovingEnv(seed=rank), -1.0, 1.0)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=300_000)
    ap.add_argument("--envs", type=int, default=8)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", type=pathlib.Path, default=pathlib.Path("out/sb3"))
    ap.add_argument("--hhma", help="the hhma binary (default: on PATH, else the scripts' build)")
    ap.add_argument("--episodes", type=int, default=100)
    a = ap.parse_args()
    # Found before training, so a missing binary costs no training run.
    a.hhma = find_hhma(a.hhma)
    print(f"hhma: {a.hhma}")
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
    # torch 2.x's exporter: opset 20, input `observation` (forward's argument
    # name), batch fixed at 1, weights in sb3-moving-raw.onnx.data; adopt
    # handles all four.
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
