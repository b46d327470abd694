"""Software-in-the-loop: a simulated MAVLink autopilot, the SITL harness, and the PX4 and
ArduCopter SITL launchers.

More in docs/modules.md."""
