"""Radio adapters behind one interface (``base.Radio``), chosen by URL scheme:
``mem://NAME`` (in-process medium), ``udp-broadcast://[IFACE_ADDR]:PORT``,
``udp-multicast://GROUP:PORT``, ``xbee:///dev/ttyUSB0?baud=115200``.
"""
