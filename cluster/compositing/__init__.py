"""Compositing: ``over``, visibility order, parallel strategies, collection.

Pure numpy; the MPI communicator is always passed in (nothing here touches
``COMM_WORLD``)::

    worker image (SparseImage, bounding rect of its brick)
        |  visibility_order(tree, camera)  -> ranks front to back
        v
    compose(workers_comm, image, order, strategy)   binary-swap | direct-send | gather
        |  only non-empty bounding rectangles travel, 48-byte header each
        v
    Piece (this rank's share of the final frame)
        |  gather(world_comm, piece or None, root=host)
        v
    full frame on the host

``composite_serial`` is the one-process path (offline render) and the
reference the strategies are tested against. ``wait_all`` waits on MPI
requests with sleeping back-off instead of MPICH's 100%-CPU polling.
See docs/compositing.md.
"""

from cluster.compositing.collect import gather
from cluster.compositing.compose import STRATEGIES, compose
from cluster.compositing.order import Assignment, assign_bricks, visibility_order
from cluster.compositing.piece import Piece
from cluster.compositing.regions import split_rect
from cluster.compositing.serial import composite_serial
from cluster.compositing.sparse import EMPTY_RECT, Rect, SparseImage, over
from cluster.compositing.waiting import wait_all

__all__ = [
    "EMPTY_RECT",
    "Assignment",
    "STRATEGIES",
    "Piece",
    "Rect",
    "SparseImage",
    "assign_bricks",
    "compose",
    "composite_serial",
    "gather",
    "over",
    "split_rect",
    "visibility_order",
    "wait_all",
]
