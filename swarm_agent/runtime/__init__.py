"""The agent runtime: one asyncio event loop per UAV wiring the pure core to a
vehicle and a radio."""
