"""hhma for Python: the trainer's own environments for gymnasium and PettingZoo.

``MovingEnv`` is the moving subtask (one UUV reaching a moving target point),
``MovingVecEnv`` the same with N environments stepped in Rust per call.
``SearchEnv`` is the search mission with the USVs' estimating and planning
decisions left to the caller (a PettingZoo AEC environment: the two decide in
turn within a tick), ``search_parallel_env`` the same behind PettingZoo's
turn-based parallel wrapper, ``SearchVecEnv`` N of them answered per call. Every observation, reward and reset comes from
the Rust code that ``hhma train`` and the vehicle computers run (the native
module ``hhma._hhma``), so a policy trained here sees exactly what the agents
will feed it. Export it with ``torch.onnx.export`` and make it a contract file
with ``hhma policy adopt``.
"""

from hhma.moving import MovingEnv, MovingVecEnv, contract
from hhma.search import SearchEnv, SearchVecEnv, search_parallel_env

__all__ = [
    "MovingEnv",
    "MovingVecEnv",
    "SearchEnv",
    "SearchVecEnv",
    "contract",
    "search_parallel_env",
]
