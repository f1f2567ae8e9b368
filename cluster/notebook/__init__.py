"""Jupyter front end (extra ``[notebook]``): :class:`Viewer`, a jupyter_rfb widget
showing a service's frames, with the web page's pointer navigation.

::

    import cluster
    from cluster.notebook import Viewer

    service = cluster.launch("builtin:phantom", workers=2)
    viewer = Viewer(service.address, size=(512, 512))
    viewer                      # drag orbits, shift-drag pans, wheel zooms
    viewer.style = {"depth_cue": {"enabled": False}}   # merge patch of the shared style
    frame = viewer.snapshot()   # (H, W, 3) uint8
    viewer.play(rate=12)        # a time series: pause(), seek(step), viewer.step
"""

from cluster.notebook.viewer import Viewer

__all__ = ["Viewer"]
