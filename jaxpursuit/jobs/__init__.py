"""The jobs: training (`host_loop`, the host loop around the fused chunk), a run's evaluation record and head
to head (`eval_record`), cross-play (`crossplay`) and the NumPy export (`export_actor`). Each owns its output."""
