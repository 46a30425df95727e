"""The run directory: one atomic writer, the metrics log, checkpoints, policy directories, and loading a
run or a policy without side effects. Host side; imports the experiment layer, never the CLIs."""
