"""Software-in-the-loop pieces: a simulated MAVLink autopilot (``autopilot_sim``) that a
real agent, talking real MAVLink through MAVSDK, cannot tell from a PX4 flight
controller where the agent depends on it. May import ``swarm_agent.core``,
``swarm_agent.sim.models`` and MAVSDK; never the runtime.
"""
