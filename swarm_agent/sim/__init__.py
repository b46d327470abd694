"""The built-in simulator: world models, the simulated world, virtual time, and
what is built on them (scenario runner, metrics, figures).

- ``models``  pure numpy models stepped by ``dt``: vehicles, GPS, radio loss.
- ``world``   ``SimWorld``: the models on one event loop, handing out ``Vehicle``
              and ``Radio`` handles and publishing ground truth.
- ``vloop``   ``VirtualTimeEventLoop`` and ``run_virtual``: run asyncio code with a
              clock that jumps to the next timer instead of waiting.

``models``, ``world`` and ``vloop`` import only numpy, pymap3d, ``swarm_agent.core``
and the ``sim://`` vehicle and radio adapters — never the runtime — so the agent
runs against them unchanged.
"""
