"""Adapters that let other RL libraries use this package's replay buffers.

* :mod:`curiosity_replay.integrations.sb3`: every buffer as a Stable-Baselines3 ``replay_buffer_class``
  (imports ``stable_baselines3``; import that module explicitly).
"""
