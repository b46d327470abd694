"""What a flight leaves, read alike for simulated, SITL and real flights: trajectories,
metrics, figures, statistics and flight reports from agent logs."""
