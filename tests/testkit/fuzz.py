"""Hypothesis strategies for hostile protocol messages (shared by the fuzz tests).

A message is a list of ZeroMQ frames as a DEALER sends them. The mix:
random msgpack maps over the protocol's field names with values of every
type (NaN, Inf, huge ints, bytes, nested containers), mutated valid requests
(bit flips, truncation, insertions), plain random bytes, deeply nested data,
oversized headers (above the header cap but below ZeroMQ's frame limit),
wrong multipart framing, and a few *valid* updates (tiny frames only).
"""

from __future__ import annotations

import math

import msgpack
from hypothesis import strategies as st

from cluster.protocol import messages as P

FIELDS = [
    "type",
    "id",
    "v",
    "t",
    "view",
    "style",
    "patch",
    "encoding",
    "quality",
    "eye",
    "size",
    "sets",
]
TYPES = [*P.REQUEST_TYPES, "", "HELLO", "frame ", "evil", "set_views"]

scalars = st.one_of(
    st.none(),
    st.booleans(),
    st.integers(min_value=-(2**63), max_value=2**64 - 1),
    st.floats(allow_nan=True, allow_infinity=True),
    st.sampled_from([math.nan, math.inf, -math.inf, 1e308, -0.0, 5e-324]),
    st.text(max_size=20),
    st.binary(max_size=20),
    st.sampled_from(TYPES),
)
values = st.recursive(
    scalars,
    lambda inner: st.one_of(
        st.lists(inner, max_size=5),
        st.dictionaries(st.sampled_from(FIELDS) | st.text(max_size=8), inner, max_size=5),
    ),
    max_leaves=20,
)

# Valid-looking documents with hostile values in known places.
view_docs = st.fixed_dictionaries(
    {},
    optional={
        "eye": st.lists(scalars, max_size=4),
        "center": st.lists(st.floats(), min_size=3, max_size=3),
        "up": values,
        "size": st.lists(st.integers(-5, 10**6), max_size=3),
        "projection": st.sampled_from(["orthographic", "perspective", "fisheye", 3]),
        "fov_y": scalars,
        "ortho_height": scalars,
    },
)
style_docs = st.fixed_dictionaries(
    {},
    optional={
        "sampling": scalars,
        "background": st.lists(scalars, max_size=4),
        "light": values,
        "sets": st.lists(
            st.fixed_dictionaries(
                {},
                optional={
                    "transfer": st.fixed_dictionaries(
                        {}, optional={"points": st.lists(st.lists(scalars, max_size=6))}
                    ),
                    "silhouette": st.dictionaries(
                        st.sampled_from(["width", "fade", "opacity", "color", "enabled", "x"]),
                        scalars,
                    ),
                    "tone": values,
                },
            ),
            max_size=10,
        ),
    },
)


def _pack(obj) -> bytes:
    return msgpack.packb(obj, use_bin_type=True)


@st.composite
def random_maps(draw, ids: st.SearchStrategy) -> list[bytes]:
    header = draw(st.dictionaries(st.sampled_from(FIELDS), values, max_size=6))
    if draw(st.booleans()):
        header["type"] = draw(st.sampled_from(TYPES))
    if isinstance(header.get("view"), dict):
        header["view"]["size"] = [0, 0]  # a random view is never accepted: no big renders
    if draw(st.integers(0, 9)) < 8:
        header["id"] = draw(ids)
    return [_pack(header)]


@st.composite
def bad_documents(draw, ids: st.SearchStrategy) -> list[bytes]:
    if draw(st.booleans()):
        header = {"type": "set_view", "view": draw(view_docs)}
        header["size"] = [0, 0]
        header["view"]["size"] = [0, 32]  # never accepted: no render from these
    else:
        doc = draw(style_docs)
        doc["sampling"] = draw(st.sampled_from([0, -1, math.nan, "x", 100]))
        header = {"type": "set_style", "style": doc}
    header["patch"] = draw(st.booleans())
    header["id"] = draw(ids)
    return [_pack(header)]


@st.composite
def mutated(draw, ids: st.SearchStrategy) -> list[bytes]:
    base = bytearray(
        _pack(
            {
                "type": draw(st.sampled_from(P.REQUEST_TYPES)),
                "id": draw(ids),
                "view": {"eye": [1.0, 2.0, 3.0], "size": [0, 0]},
                "encoding": "raw",
            }
        )
    )
    for _ in range(draw(st.integers(1, 6))):
        op = draw(st.integers(0, 2))
        pos = draw(st.integers(0, max(0, len(base) - 1)))
        if op == 0 and base:
            base[pos] ^= 1 << draw(st.integers(0, 7))
        elif op == 1:
            del base[pos:]
        else:
            base[pos:pos] = draw(st.binary(min_size=1, max_size=4))
    return [bytes(base)]


def nested(depth: int) -> bytes:
    """A header whose ``style`` holds ``depth`` nested arrays (built as bytes)."""
    head = _pack({"type": "set_style", "id": "deep", "patch": True})
    head = bytes([head[0] + 1]) + head[1:]  # one more map entry
    return head + _pack("style") + b"\x81" + _pack("sets") + b"\x91" * depth + b"\x90"


FRAMING_CASES = [
    [b""],
    [b"", b""],
    [_pack({"type": "hello", "id": 1}), b"extra"],
    [b"", _pack({"type": "hello", "id": 2}), b"x"],
    [b"", b"", _pack({"type": "hello", "id": 3})],
    [_pack([1, 2, 3])],
    [_pack("hello")],
    [b"\xc1"],
    [b"\x80" + b" " * (P.MAX_HEADER_BYTES + 10)],  # over the header cap
    [_pack({"type": "hello", "id": 4, "pad": "x" * (P.MAX_HEADER_BYTES - 100)})],
    [nested(11)],
    [nested(40)],
    [nested(2000)],
    [_pack({"type": "set_style", "id": 5, "style": "preset:" + "x" * 5000})],
    [_pack({"type": "set_style", "id": 6, "style": {"sets": [{}] * 9}})],
    [_pack({"type": "set_view", "id": 7, "view": {"size": [4097, 2]}})],
    [_pack({"type": "frame", "id": 8, "encoding": "raw", "quality": 0})],
    [_pack({"type": "subscribe", "id": 9, "encoding": "gif"})],
    [_pack({1: "int key"})],
]
framing = st.sampled_from(FRAMING_CASES)


def messages(ids: st.SearchStrategy, valid: st.SearchStrategy | None = None):
    """One hostile message (list of frames); ``valid`` adds rare valid requests."""
    parts = [
        random_maps(ids),
        bad_documents(ids),
        mutated(ids),
        st.binary(max_size=64).map(lambda b: [b]),
        framing,
    ]
    strategy = st.one_of(*parts)
    if valid is not None:
        strategy = st.one_of(strategy, strategy, strategy, strategy, valid)
    return strategy


# -- a fast generator, driven by hypothesis-chosen seeds and kinds ---------------------
#
# Hypothesis draws structured values at roughly a thousand leaves a second, too
# slow for 10,000 messages against a live service. The service fuzz therefore
# lets hypothesis choose, per message, a *kind* (0..KINDS-1) and per batch a
# seed; this generator expands them with ``random.Random``. On failure,
# hypothesis shrinks the kinds and the seed to a small reproducible batch.

#: 0 random map, 1 bad document, 2 mutated, 3 bytes, 4 framing, 5 valid read,
#: 6 frame request, 7 valid update.
KINDS = 8


def rand_scalar(rng):
    k = rng.randrange(9)
    if k == 0:
        return None
    if k == 1:
        return rng.random() < 0.5
    if k == 2:
        return rng.choice([0, 1, -1, 2**63 - 1, -(2**63), 2**64 - 1, rng.randrange(-1000, 1000)])
    if k == 3:
        return rng.choice([math.nan, math.inf, -math.inf, 1e308, -0.0, 5e-324, rng.uniform(-5, 5)])
    if k == 4:
        return "".join(chr(rng.randrange(32, 0x2FF)) for _ in range(rng.randrange(12)))
    if k == 5:
        return bytes(rng.randrange(256) for _ in range(rng.randrange(12)))
    if k == 6:
        return rng.choice(TYPES)
    if k == 7:
        return rng.choice(P.ENCODINGS + ("gif", ""))
    return rng.choice(FIELDS)


def rand_value(rng, depth: int = 0):
    k = rng.randrange(6 if depth < 4 else 1)
    if k in (0, 1, 2):
        return rand_scalar(rng)
    if k in (3, 4):
        return [rand_value(rng, depth + 1) for _ in range(rng.randrange(5))]
    return {
        rng.choice(FIELDS + ["x", "points", "width", "enabled"]): rand_value(rng, depth + 1)
        for _ in range(rng.randrange(5))
    }


def rand_id(rng, seq: int):
    """Mostly the sequence number; sometimes a hostile id."""
    if rng.random() < 0.85:
        return seq
    return rng.choice(
        [None, "s" * rng.randrange(200), [seq], {"a": 1}, 1.5, True, b"id", f"x{seq}"]
    )


def valid_update(rng, size: tuple[int, int]) -> dict:
    if rng.random() < 0.5:
        eye = [rng.uniform(-3, 3), rng.uniform(-3, 3), rng.uniform(2, 3)]
        return {"type": "set_view", "view": {"eye": eye, "size": list(size)}, "patch": True}
    patch = rng.choice(
        [
            {"sampling": rng.choice([1.0, 1.5, 2.0])},
            {"background": [rng.random(), rng.random(), rng.random()]},
            {"sets": [{"silhouette": {"width": round(rng.random(), 2)}}]},
            {"depth_cue": {"enabled": rng.random() < 0.5}},
        ]
    )
    return {"type": "set_style", "style": patch, "patch": True}


def rand_message(rng, kind: int, seq: int, size: tuple[int, int] = (32, 32)) -> list[bytes]:
    """One message of ``kind`` (see KINDS); ``seq`` becomes its id most of the time."""
    rid = rand_id(rng, seq)
    if kind == 0:
        header = {rng.choice(FIELDS): rand_value(rng) for _ in range(rng.randrange(7))}
        if rng.random() < 0.7:
            header["type"] = rng.choice(TYPES)
        header["id"] = rid
        if isinstance(header.get("view"), dict):
            header["view"]["size"] = [0, 0]
        return [_pack(header)]
    if kind == 1:
        if rng.random() < 0.5:
            view = {f: rand_value(rng) for f in rng.sample(["eye", "up", "fov_y", "center"], 2)}
            view["size"] = rng.choice([[0, 32], [32], [-1, 5], [4097, 1], "32x32", [1.5, 2]])
            header = {"type": "set_view", "view": view}
        else:
            style = {"sampling": rng.choice([0, -1, math.nan, math.inf, "x", 100, None])}
            style.update({rng.choice(["sets", "light", "tone", "x"]): rand_value(rng)})
            header = {"type": "set_style", "style": style}
        header["patch"] = rng.choice([True, False, "yes", None, 1])
        header["id"] = rid
        return [_pack(header)]
    if kind == 2:
        base = bytearray(
            _pack(
                {
                    "type": rng.choice(P.REQUEST_TYPES),
                    "id": rid,
                    "view": {"eye": [1.0, 2.0, 3.0], "size": [0, 0]},
                    "encoding": "raw",
                }
            )
        )
        for _ in range(rng.randrange(1, 6)):
            op, pos = rng.randrange(3), rng.randrange(max(1, len(base)))
            if op == 0 and base:
                base[pos] ^= 1 << rng.randrange(8)
            elif op == 1:
                del base[pos:]
            else:
                base[pos:pos] = bytes(rng.randrange(256) for _ in range(rng.randrange(1, 4)))
        return [bytes(base)]
    if kind == 3:
        return [bytes(rng.randrange(256) for _ in range(rng.randrange(64)))]
    if kind == 4:
        return list(rng.choice(FRAMING_CASES))
    if kind == 5:
        return [_pack({"type": rng.choice(["hello", "stats", "unsubscribe"]), "id": rid})]
    if kind == 6:
        enc = rng.choice(P.ENCODINGS)
        return [
            _pack({"type": "frame", "id": rid, "encoding": enc, "quality": rng.randrange(1, 101)})
        ]
    header = valid_update(rng, size)
    header["id"] = rid
    return [_pack(header)]
