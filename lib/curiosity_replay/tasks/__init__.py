"""The drifting tasks: the paper's schedules of the changing variable (``schedules``, read from the
Appendix B tables), the non-stationary environments (``envs``, which registers the Gymnasium ids) and the
drifting tasks that drive them by a schedule (``scheduled``)."""
