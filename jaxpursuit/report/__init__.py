"""Reports of results: tables (the paper's Tables 2-4, the cross-play matrix), learning curves (Figure 6)
and the cross-play heatmap. Episode pictures (Figures 7-11, animations) are in `jaxpursuit.viz`."""
