"""The wire between the host and its clients, shared by both sides.

- :mod:`cluster.protocol.messages`: the message schema (request and reply
  types, fields, limits, error codes), packing and validation; its error
  codes and ``ProtocolError`` live in :mod:`cluster.protocol.errors`;
- :mod:`cluster.protocol.pixels`: the one float -> 8-bit step and the frame
  encodings (JPEG, PNG, raw);
- :mod:`cluster.protocol.quality`: what a frame is (draft or still, its
  level, its refinement pass), as the host sets it and as a client reads it;
  a frame request's ``render`` map; the draft JPEG quality rule.

Nothing here imports the host, the clients or any socket library; the host,
the Python client, the web gateway and the benchmarks all import this package
(``docs/protocol.md``).
"""
