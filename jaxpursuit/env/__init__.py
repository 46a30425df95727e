"""The pursuit-evasion simulator: dynamics, geometry, scene, rewards, opponents, observations, env."""

from jaxpursuit.env.dynamics import CarState
from jaxpursuit.env.opponents import OpponentState
from jaxpursuit.env.params import B_KINDS, EnvParams
from jaxpursuit.env.pursuit import EnvState, PursuitEnv
from jaxpursuit.env.scene import Obstacles

__all__ = ["B_KINDS", "CarState", "EnvParams", "EnvState", "Obstacles", "OpponentState", "PursuitEnv"]
