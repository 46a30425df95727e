"""The experiment layer: a validated config -> the env, the agent, the stages and the jitted programs a run
builds (`setup`), XLA's compile counts per program (`compile_counter`), what the config asks of the machine
(`resources`), the cross-play players (`players`) and the device meshes (`parallel`). No I/O."""
