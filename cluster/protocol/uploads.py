"""The ``upload_sphere`` request (docs/protocol.md#upload_sphere): its one field, checked.

Pure Python: the host front and the clients both use it. Here only the
field's type is checked; the host decodes the PNG and refuses a bad one
(``bad_value``, field ``png``) with its state unchanged.
"""

from __future__ import annotations

from typing import Any

from cluster.protocol.errors import E_BAD_MESSAGE, ProtocolError

UPLOAD_SPHERE = "upload_sphere"


def upload_request(header: dict[str, Any]) -> dict[str, Any]:
    """The body of an ``upload_sphere`` request: ``png``, the PNG file's bytes."""
    png = header.get("png")
    if not isinstance(png, bytes | bytearray) or not png:
        raise ProtocolError(
            E_BAD_MESSAGE, "upload_sphere needs a binary field 'png' (a PNG file's bytes)", "png"
        )
    return {"png": bytes(png)}
