"""Small topic-based control scripts for a running ``sim_node`` (and ``steer_node``).

Each is a short, documented example meant to be copied; run them from the venv:

- ``python -m swimmer_sim.scripts.set_frequency 1.5``: command a drive frequency (Hz).
- ``python -m swimmer_sim.scripts.sweep_frequencies 0.1 0.25 0.5 1 2``: command each frequency
  for a few cycles and print the measured net displacement per cycle next to the offline
  prediction.
- ``python -m swimmer_sim.scripts.send_goals 0.5 -0.5``: send goal positions to steer_node one
  after another and report when each is reached.

Every script takes ``--namespace`` and ``--timeout`` (all waits are bounded) and has a
``main(argv=None)`` returning the exit status. The module docstrings show the equivalent
``ros2 topic pub`` / ``ros2 topic echo`` lines.
"""
