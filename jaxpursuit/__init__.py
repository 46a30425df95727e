"""jaxpursuit: a JAX-vectorised pursuit-evasion simulator and end-to-end jitted SAC."""

import importlib.util

__version__ = "0.1.0"
GYMNASIUM_ID = "jaxpursuit/Pursuit-v0"  # gymnasium.make(GYMNASIUM_ID) after `import jaxpursuit`


def register_gymnasium() -> None:
    """Register the Gymnasium id where Gymnasium is installed (the `interop` extra), by an entry-point
    string: the wrapper, and JAX's work for it, load only when `gymnasium.make` asks for it."""
    if importlib.util.find_spec("gymnasium") is None:
        return
    import gymnasium

    if GYMNASIUM_ID not in gymnasium.registry:
        gymnasium.register(id=GYMNASIUM_ID, entry_point="jaxpursuit.wrappers.gym_env:PursuitGymEnv")


register_gymnasium()
