"""hhma for Python: the trainer's own environments as gymnasium environments.

``MovingEnv`` is the moving subtask (one UUV reaching a moving target point),
``MovingVecEnv`` the same with N environments stepped in Rust per call. Every
observation, reward and reset comes from the Rust code that ``hhma train`` and
the vehicle computers run (the native module ``hhma._hhma``), so a policy trained
here sees exactly what the agents will feed it. Export it with
``torch.onnx.export`` and make it a contract file with ``hhma policy adopt``.
"""

from hhma.moving import MovingEnv, MovingVecEnv, contract

__all__ = ["MovingEnv", "MovingVecEnv", "contract"]
