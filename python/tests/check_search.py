"""Checks hhma.SearchEnv (run by python/tests/envs.rs from the repository root).

argv[1]: a JSON file with, per scenario, the digests `run_episode` gave for
some seeds with the shipped policies, and the one-line error the CLI prints
for a scenario file that does not exist.
"""

import json
import sys
import warnings

import numpy as np
import onnxruntime as ort
from pettingzoo.test import api_test, parallel_api_test

import hhma


def expect_error(kind, fn, *needles):
    try:
        fn()
    except kind as e:
        for n in needles:
            assert n in str(e), f"{e!r} lacks {n!r}"
        return str(e)
    raise AssertionError(f"no {kind.__name__} (wanted one naming {needles})")


class Shipped:
    """The shipped pi^E and pi^P on the Python onnxruntime package."""

    def __init__(self):
        self.sessions = {
            role: ort.InferenceSession(f"models/{role}.onnx") for role in ("estimating", "planning")
        }

    def __call__(self, agent, obs):
        return self.batch(agent, obs[None, :])[0]

    def batch(self, agent, obs):
        return self.sessions[agent.split("_")[0]].run(None, {"obs": obs})[0]


def play(env, seed, policy):
    """One episode through the AEC loop; returns the final infos and the
    summed rewards per agent."""
    env.reset(seed=seed)
    total = dict.fromkeys(env.possible_agents, 0.0)
    end = None
    for agent in env.agent_iter():
        obs, reward, term, trunc, info = env.last()
        total[agent] += reward
        assert env.state().shape == (49,) and env.state().dtype == np.float32
        if term or trunc:
            end = info
            env.step(None)
        else:
            assert obs.shape == env.observation_space(agent).shape
            env.step(policy(agent, obs))
    return end, total


def main(path):
    ref = json.load(open(path))
    max_time = ref["max_time"]
    policy = Shipped()

    # Driven by the shipped policies on Python's onnxruntime, the episode is
    # the one the Rust loop runs: same digest, same outcome.
    for case in ref["cases"]:
        env = hhma.SearchEnv(config=case["config"], set={"mission.max_time": max_time})
        n = len(env.possible_agents) // 2
        assert env.possible_agents[:2] == ["estimating", "planning"], env.possible_agents
        for seed, want in zip(case["seeds"], case["digests"]):
            end, total = play(env, seed, policy)
            assert end["digest"] == want, f"{case['config']} seed {seed}: {end} vs {want}"
            assert end["fallbacks"] == 0, end
            assert all(np.isfinite(v) for v in total.values()), total
            assert n == case["formations"]

    # The vector env: mission i's k-th episode is seed s + i + k*N, and each
    # is the same episode as above, digest for digest.
    paper = ref["cases"][0]
    want = dict(zip(paper["seeds"], paper["digests"]))
    n, first = 3, paper["seeds"][0]
    vec = hhma.SearchVecEnv(n, set={"mission.max_time": max_time}, seed=first)
    agent, obs, state = vec.reset()
    assert vec.seeds == [first, first + 1, first + 2], vec.seeds
    done = {}
    for _ in range(4 * int(max_time) * 2):  # two decisions a tick, at most two episodes each
        if set(want) <= set(done):
            break
        assert obs.shape[0] == n and state.shape == (n, 49), (obs.shape, state.shape)
        rewards, ended, agent, obs, state = vec.step(policy.batch(agent, obs))
        assert all(r.shape == (n,) for r in rewards.values())
        for i, end in ended.items():
            seed = vec.seeds[i] - n  # mission i has moved on to its next seed
            done[seed] = end["digest"]
    for seed, digest in want.items():
        assert seed in done, f"vector env: seed {seed} never finished ({sorted(done)})"
        assert done[seed] == digest, f"vector env seed {seed}: {done[seed]} vs {digest}"

    # PettingZoo's own conformance checks, as they are.
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        api_test(hhma.SearchEnv(set={"mission.max_time": 40}), num_cycles=200)
        parallel_api_test(hhma.search_parallel_env(set={"mission.max_time": 40}), num_cycles=200)
        api_test(
            hhma.SearchEnv(config="configs/two-formations.toml", links="lossy", set={"mission.max_time": 20}),
            num_cycles=100,
        )

    # NaN and out-of-bounds actions: the planner's safe default, counted.
    env = hhma.SearchEnv(set={"mission.max_time": 5})
    env.reset(seed=1)
    for agent in env.agent_iter():
        obs, _, term, trunc, info = env.last()
        if term or trunc:
            assert info["fallbacks"] == 10 and info["ticks"] == 5, info
            env.step(None)
        else:
            env.step(np.full(env.action_space(agent).shape, np.nan))

    # Bad input: shapes name what was expected; scenario errors are the CLI's line.
    env.reset(seed=1)
    expect_error(ValueError, lambda: env.step(np.zeros(4)), "(5,)", "(4,)")
    got = expect_error(ValueError, lambda: hhma.SearchEnv(config="configs/nope.toml"))
    assert got == ref["missing_config_error"], (got, ref["missing_config_error"])
    expect_error(ValueError, lambda: hhma.SearchEnv(set={"sonar.range": "far"}), "sonar.range")
    expect_error(ValueError, lambda: hhma.SearchEnv(links="no-such-preset"), "no-such-preset")
    expect_error(ValueError, lambda: hhma.SearchEnv(moving_policy="models/none.onnx"), "none.onnx")
    print("all checks passed")


if __name__ == "__main__":
    main(sys.argv[1])
