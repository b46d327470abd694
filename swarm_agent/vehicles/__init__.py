"""Flight-controller adapters behind one interface (``base.Vehicle``).

``open_vehicle(url, ...)`` picks the backend by URL scheme: ``sim://`` (in-process
kinematic vehicle) or ``udp://``, ``tcp://``, ``serial://`` (MAVSDK).
"""
