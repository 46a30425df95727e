"""Views of `PursuitEnv` for other libraries, each in an optional extra:

    from jaxpursuit.wrappers import PursuitGymEnv, PursuitVectorEnv, PursuitParallelEnv   # ".[interop]"
    from jaxpursuit.wrappers import PursuitGymnax                                         # ".[gymnax]"
    from jaxpursuit.wrappers import PursuitMARL                                           # ".[marl]"

`PursuitGymEnv` is one env for A (B scripted by the params, or a trained actor: `PursuitGymEnv.self_play`),
`PursuitVectorEnv` N of them stepped as one jitted batch, `PursuitParallelEnv` both cars as PettingZoo
agents; `PursuitGymnax` is A's side as a gymnax `Environment` ("Pursuit-v0") and `PursuitMARL` both cars
as a JaxMARL `MultiAgentEnv`. The core package never imports this one; each name loads its library on
first use, and a missing library's ImportError names the extra to install.
"""

from __future__ import annotations

from typing import Any

_WHERE = {"PursuitGymEnv": "gym_env", "PursuitVectorEnv": "vector_env", "PursuitParallelEnv": "parallel_env",
          "PursuitGymnax": "gymnax", "PursuitMARL": "jaxmarl"}
__all__ = list(_WHERE)


def __getattr__(name: str) -> Any:
    if name not in _WHERE:
        raise AttributeError(f"module 'jaxpursuit.wrappers' has no attribute {name!r}")
    import importlib

    try:
        module = importlib.import_module(f"jaxpursuit.wrappers.{_WHERE[name]}")
    except ModuleNotFoundError as e:
        if (e.name or "").split(".")[0] not in ("gymnasium", "pettingzoo"):
            raise
        raise ModuleNotFoundError(f"{name} needs {e.name}: pip install -e \".[interop]\"", name=e.name) from e
    return getattr(module, name)
