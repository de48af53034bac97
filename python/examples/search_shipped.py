"""Plays the search task through hhma.SearchEnv with the shipped pi^E and pi^P
on Python's onnxruntime, the way an outside learner's policies would act.

Each episode's digest is the one `hhma episode --planner rl --seed S
--max-time T` prints for the same scenario: the environment is the deployed
mission, decision for decision. Then it times the environment with random
actions (median of 5 runs): decisions and ticks per second of one SearchEnv,
and of a SearchVecEnv of --envs missions answered per call.

    .venv/bin/python python/examples/search_shipped.py --seeds 1 2 3
    .venv/bin/python python/examples/search_shipped.py --config configs/two-formations.toml --links lossy
"""

import argparse
import statistics
import time

import numpy as np
import onnxruntime as ort

import hhma


def play(env, seed, act):
    """One episode; returns the end info and the summed rewards per agent."""
    env.reset(seed=seed)
    total = dict.fromkeys(env.possible_agents, 0.0)
    end, decisions = None, 0
    for agent in env.agent_iter():
        obs, reward, term, trunc, info = env.last()
        total[agent] += reward
        if term or trunc:
            end = info
            env.step(None)
        else:
            env.step(act(agent, obs))
            decisions += 1
    return end, total, decisions


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--config", default="configs/paper.toml")
    ap.add_argument("--links", default=None)
    ap.add_argument("--max-time", type=float, default=300.0)
    ap.add_argument("--seeds", type=int, nargs="+", default=[1, 2, 3])
    ap.add_argument("--models", default="models")
    ap.add_argument("--envs", type=int, default=8)
    args = ap.parse_args()

    env = hhma.SearchEnv(
        config=args.config, links=args.links, set={"mission.max_time": args.max_time}
    )
    sessions = {
        role: ort.InferenceSession(f"{args.models}/{role}.onnx")
        for role in ("estimating", "planning")
    }

    def shipped(agent, obs):
        return sessions[agent.split("_")[0]].run(None, {"obs": obs[None, :]})[0][0]

    print(f"agents: {', '.join(env.possible_agents)}")
    for seed in args.seeds:
        end, total, _ = play(env, seed, shipped)
        outcome = f"found after {end['time']:.0f} s" if end["success"] else "not found"
        returns = ", ".join(f"{a} {r:.1f}" for a, r in total.items())
        print(f"seed {seed}: {outcome}, digest {end['digest']}, returns: {returns}")

    rng = np.random.default_rng(0)

    def random_action(agent, obs):
        space = env.action_space(agent)
        return rng.uniform(space.low, space.high).astype(np.float32)

    rates = []
    for run in range(5):
        t0 = time.perf_counter()
        end, _, decisions = play(env, 1000 + run, random_action)
        rates.append((decisions / (time.perf_counter() - t0), end["ticks"]))
    med = statistics.median(r for r, _ in rates)
    per_tick = 2 * (len(env.possible_agents) // 2)
    print(
        f"SearchEnv, random actions: {med:.0f} decisions/s = {med / per_tick:.0f} ticks/s "
        f"(median of 5 episodes of {args.max_time:.0f} s)"
    )

    vec = hhma.SearchVecEnv(
        args.envs, config=args.config, links=args.links, set={"mission.max_time": args.max_time}
    )
    vec_rates = []
    for run in range(5):
        agent, obs, _ = vec.reset(seed=2000 + run * args.envs)
        t0, steps = time.perf_counter(), 0
        while steps < 2000:
            space = vec.action_space(agent)
            a = rng.uniform(space.low, space.high, size=(args.envs, space.shape[0]))
            _, _, agent, obs, _ = vec.step(a.astype(np.float32))
            steps += 1
        vec_rates.append(steps * args.envs / (time.perf_counter() - t0))
    vmed = statistics.median(vec_rates)
    print(
        f"SearchVecEnv({args.envs}), random actions: {vmed:.0f} decisions/s = "
        f"{vmed / per_tick:.0f} ticks/s ({vmed / med:.2f}x one SearchEnv; median of 5 runs of 2000 steps)"
    )


if __name__ == "__main__":
    main()
