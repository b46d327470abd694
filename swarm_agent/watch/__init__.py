"""What an operator sees: the base station's read-only view of the swarm (``base
watch``: terminal, web page, JSON-lines log) and the animated replay of a run."""
