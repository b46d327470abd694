"""Flight-controller adapters behind one interface (``base.Vehicle``).

``open_vehicle(url, ...)`` asks the driver of the URL's scheme (``drivers.DRIVERS``):
``sim://`` (in-process kinematic vehicle) or ``udp://``, ``tcp://``, ``serial://`` (MAVSDK).
"""
