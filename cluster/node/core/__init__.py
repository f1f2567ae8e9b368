"""The shared core of the brick renderers: what GL and CPU decide alike (pure numpy).

::

    occupancy  block min / max -> occupied blocks -> empty-space distances, walk box
    frames     owned box, screen rectangle, the start and end of a frame (BrickFrames),
               stats keys, clip planes, the ray stop
    errors     RendererError

``cluster.node.gl`` and ``cluster.node.cpu`` build on it and differ only in
how they cast the rays.
"""
