"""The simulated gear behind sim_plant, in ROS-free parts the node wires together.

- :mod:`.gear`: the plant as the hardware nodes' topics see it (the one closed loop's gear
  half, the servos' safety rules, the emulated IMU, what is due to be published when);
- :mod:`.servo_link`: the simulated servos as emulated AX-18As on a pseudo-terminal;
- :mod:`.answers`: the IMU samples and the commands that answer them (lockstep, latency);
- :mod:`.start_gate`: when a landing may start (autostart, waiting for observers, sim/start).

Each takes the wall clock as an argument (``now``, seconds of time.monotonic) where it needs
one, so the node owns time and the tests can step it.
"""
