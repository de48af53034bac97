"""Throughput of the Python moving environments against the same environments
stepped in a Rust loop, measured in one run (medians of --repeats):

    .venv/bin/python python/examples/bench_moving.py

Prints env steps per second of MovingVecEnv (16 envs, one batched step call),
of MovingEnv (one env, one call per step) and of the Rust loop, and the ratios.
"""

import argparse
import statistics
import time

import numpy as np

import hhma


def rate(step, n_calls, per_call):
    t = time.perf_counter()
    for _ in range(n_calls):
        step()
    return n_calls * per_call / (time.perf_counter() - t)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--envs", type=int, default=16)
    ap.add_argument("--calls", type=int, default=5000)
    ap.add_argument("--repeats", type=int, default=5)
    a = ap.parse_args()
    c = hhma.contract()
    rng = np.random.default_rng(0)
    vec = hhma.MovingVecEnv(a.envs, seed=1)
    vec.reset(seed=1)
    batch = rng.uniform(c.action_low, c.action_high, (a.envs, c.action_low.size)).astype(np.float32)
    one = hhma.MovingEnv(seed=1)
    one.reset(seed=1)
    single = batch[0].copy()

    def one_step():
        _, _, term, trunc, _ = one.step(single)
        if term or trunc:
            one.reset()

    vec_rates, one_rates, rust_rates = [], [], []
    for _ in range(a.repeats):
        vec_rates.append(rate(lambda: vec.step(batch), a.calls, a.envs))
        one_rates.append(rate(one_step, a.calls, 1))
        rust_rates.append(vec.rust_rollout_rate(a.calls))
    v, o, r = (statistics.median(x) for x in (vec_rates, one_rates, rust_rates))
    print(f"MovingVecEnv ({a.envs} envs, batched): {v:12,.0f} env-steps/s  ({v / r:.2f} x Rust)")
    print(f"MovingEnv (1 env, per step):     {o:12,.0f} env-steps/s  ({o / r:.2f} x Rust)")
    print(f"Rust loop ({a.envs} envs):              {r:12,.0f} env-steps/s")


if __name__ == "__main__":
    main()
