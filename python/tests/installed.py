"""Checks the package as `pip install ./python` installed it (run by
scripts/test.sh after the install): the installed hhma, not a source tree,
passes gymnasium's and PettingZoo's conformance checks."""

import sys
import warnings

from gymnasium.utils.env_checker import check_env
from pettingzoo.test import api_test

import hhma

assert "site-packages" in hhma.__file__, f"hhma imported from {hhma.__file__}, not the install"
with warnings.catch_warnings():
    warnings.simplefilter("ignore")
    check_env(hhma.MovingEnv())
    api_test(hhma.SearchEnv(set={"mission.max_time": 20}), num_cycles=50)
print(f"installed hhma ({hhma.__file__}) passed", file=sys.stderr)
