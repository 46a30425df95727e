"""Classical baselines beside the learned policies: pursuit controllers and an evasive B (`controllers`)."""
