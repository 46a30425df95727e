"""jaxpursuit: a JAX-vectorised pursuit-evasion simulator and end-to-end jitted SAC."""

__version__ = "0.1.0"
