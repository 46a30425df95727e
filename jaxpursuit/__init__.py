"""jaxpursuit: a JAX-vectorised pursuit-evasion simulator and end-to-end jitted SAC."""

__version__ = "0.1.0"
GYMNASIUM_ID = "jaxpursuit/Pursuit-v0"  # gymnasium.make(GYMNASIUM_ID) after `import jaxpursuit`


def register_gymnasium() -> None:
    """Register the Gymnasium id where Gymnasium is installed (the `interop` extra), by an entry-point
    string: the wrapper, and JAX's work for it, load only when `gymnasium.make` asks for it. Gymnasium is
    the one optional library `import jaxpursuit` imports (about 0.3 s), and only where it is installed."""
    try:
        import gymnasium
    except ImportError:
        return

    if GYMNASIUM_ID not in gymnasium.registry:
        gymnasium.register(id=GYMNASIUM_ID, entry_point="jaxpursuit.wrappers.gym_env:PursuitGymEnv")


register_gymnasium()
