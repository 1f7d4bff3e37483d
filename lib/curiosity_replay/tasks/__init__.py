"""The drifting tasks: the paper's schedules of the changing variable (``schedules``, read from the
Appendix B tables) and the non-stationary environments that follow them (``envs``, Gymnasium ids)."""
