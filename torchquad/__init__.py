"""torchquad: a pure-PyTorch batched quadrotor simulator and TorchRL training stack.

Layers (nothing imports from a layer above it):
``frames`` → ``airframe`` / ``dynamics`` → ``envs`` / ``transforms`` (→ ``recipes/``, outside the package).
Quaternions are (w, x, y, z) everywhere; see :mod:`torchquad.frames`.
"""

from . import airframe, dynamics, frames
from .airframe import Airframe, crazyflie2

__version__ = "0.1.0"
__all__ = ["frames", "airframe", "dynamics", "Airframe", "crazyflie2", "__version__"]
