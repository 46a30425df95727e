"""Pictures of episodes (host side, headless): `record` plays and stores episodes, `figures` draws the
paper's trajectory and time-series figures (Figures 7-11), `animation` writes an episode to GIF/MP4.
Learning curves (Figure 6) and tables are in `jaxpursuit.report`."""
