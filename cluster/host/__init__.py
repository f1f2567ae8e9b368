"""Rank 0 of the service: state, ZeroMQ front, MPI broadcast, encoding.

::

    clients (DEALER) --> front.py (ROUTER, the only zmq user here)
                           |  protocol.py: msgpack headers, validation
                           v
                         state.py: view + style, validated, versioned, coalesced
                           |  one small MPI broadcast per frame
                           v
                         workers render + composite, gather to rank 0
                           |
                         encode.py: over background -> RGB8 -> jpeg/png/raw
                           |
                         front.py: reply / stream to subscribers (latest wins)
"""
