"""Software-in-the-loop: a simulated MAVLink autopilot (``autopilot_sim``) that a real
agent, talking real MAVLink through MAVSDK, cannot tell from a PX4 flight controller
where the agent depends on it; the SITL harness (``harness``) that runs a scenario as
agent processes against autopilot processes; the PX4 SIH launcher (``px4``).
``autopilot_sim`` may import ``swarm_agent.core``, ``swarm_agent.sim.models``,
``swarm_agent.sim.px4_rules`` and MAVSDK;
the harness also uses the runtime's key files and base station, and the simulator's
metrics, trajectory and figures — it never imports the agent itself (agents are
separate processes).
"""
