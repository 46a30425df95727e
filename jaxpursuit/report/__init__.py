"""Reports of results, host side: tables (the paper's Tables 2-4, the cross-play matrix), learning curves
(Figure 6), the cross-play heatmap, and the episode pictures (Figures 7-11): recording an episode
(`record`), drawing it (`draw`, `figures`), animating (`animation`) and rendering frames (`render`)."""
