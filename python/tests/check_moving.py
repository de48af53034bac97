"""Checks the hhma Python package (run by python/tests/envs.rs).

argv[1]: a JSON file with the trainer's observations for a seed and a fixed
action sequence; the vector env must reproduce them exactly.
"""

import json
import sys
import warnings

import numpy as np
from gymnasium.utils.env_checker import check_env

import hhma


def expect_value_error(fn, *needles):
    try:
        fn()
    except ValueError as e:
        for n in needles:
            assert n in str(e), f"{e!r} lacks {n!r}"
        return
    raise AssertionError(f"no ValueError (wanted one naming {needles})")


def main(path):
    ref = json.load(open(path))
    n, steps = ref["envs"], ref["steps"]

    # gymnasium's own conformance checker (warnings about the unbounded
    # observation space are expected: the contract bounds actions only).
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        check_env(hhma.MovingEnv())

    # Same seed, same actions: the trainer's observations, bit for bit.
    v = hhma.MovingVecEnv(n, seed=0)
    v.reset(seed=ref["seed"])
    acts = np.asarray(ref["actions"], dtype=np.float32).reshape(steps, n, 5)
    want = np.asarray(ref["observations"], dtype=np.float32).reshape(steps, n, 9)
    ended = 0
    for t in range(steps):
        obs, reward, term, trunc, info = v.step(acts[t])
        assert obs.dtype == np.float32 and obs.shape == (n, 9)
        assert np.array_equal(obs, want[t]), f"step {t}: {obs} != {want[t]}"
        assert np.all(np.isfinite(obs)) and np.all(np.isfinite(reward))
        if "final_obs" in info:
            ended += int(info["_final_obs"].sum())
    # The NaN and the far-out-of-bounds action were replaced and counted.
    assert v.fallbacks == 2, v.fallbacks
    assert ended > 0, "no episode ended in the reference run"

    # The single env reproduces the vector env's first environment.
    e = hhma.MovingEnv()
    first, _ = e.reset(seed=ref["seed"])
    v.reset(seed=ref["seed"])
    assert np.array_equal(first, v._core.observe()[0])
    obs, r, term, trunc, info = e.step(np.full(5, np.nan))
    assert info["fallbacks"] == 1 and np.all(np.isfinite(obs))

    # Bad input: a ValueError naming the expected shape, or the dtype.
    expect_value_error(lambda: e.step(np.zeros(4)), "(5,)", "(4,)")
    expect_value_error(lambda: e.step(np.array(["a"] * 5)), "dtype")
    expect_value_error(lambda: v.step(np.zeros((n, 5, 1))), f"({n}, 5)")

    rate = v.rust_rollout_rate(200)
    assert rate > 0
    print("all checks passed")


if __name__ == "__main__":
    main(sys.argv[1])
