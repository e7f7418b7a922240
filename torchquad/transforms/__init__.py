"""TorchRL transforms for robustness and sim-to-real: sensor noise and latency.

All are off unless added to an env, batched over ``[num_envs]``, follow the data's device, never sync with
the host, and handle partial resets (only rows whose ``"_reset"`` is set are re-initialised)::

    from torchrl.envs import Compose, TransformedEnv
    from torchquad.envs import PointToPointEnv
    from torchquad.transforms import ActionDelay, ObservationDelay, ObservationNoise

    env = TransformedEnv(PointToPointEnv(num_envs=1024), Compose(
        ActionDelay(1),                       # 20 ms actuation latency at 50 Hz
        ObservationDelay(1),                  # 20 ms sensing latency
        ObservationNoise(lin_vel=0.05, ang_vel=0.05, projected_gravity=0.01, goal=0.02, seed=0),
    ))
"""

from .delay import ActionDelay, ObservationDelay, seed_hover_action
from .noise import OBSERVATION_GROUPS, ObservationNoise

__all__ = ["ActionDelay", "ObservationDelay", "ObservationNoise", "OBSERVATION_GROUPS", "seed_hover_action"]
