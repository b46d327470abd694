"""The agent runtime: one asyncio event loop per UAV wiring the pure core to a
vehicle and a radio. May import ``core``, ``vehicles``, ``radios`` and ``config``;
reads time only from the running loop (or injected clocks)."""
