"""The built-in simulator: pure models of vehicles, GPS and radio (``models``, ``channel``)
and PX4's rules over them (``px4_rules``, also ``autopilot-sim``'s), stepped on one event
loop by ``world``, in virtual time (``vloop``), handing out the simulated vehicle
(``vehicle``) and radio the agent flies unchanged."""
