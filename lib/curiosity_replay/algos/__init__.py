"""The algorithms of the paper: replay buffers (``buffers``), the SNR task-boundary detector (``detector``),
the curiosity ensemble (``curiosity``), SAC (``sac``) and the stacked networks and fused optimiser they share
(``nn``). Nothing here knows about experiments, files or the paper artifact."""
