"""Agents: networks (actor, twin critic), the replay buffer and SAC."""
