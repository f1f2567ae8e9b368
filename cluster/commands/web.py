"""``npr-cluster web``: the browser gateway (page + WebSocket <-> ZeroMQ bridge)."""

from __future__ import annotations

import argparse
import re
from typing import TYPE_CHECKING

from cluster.errors import UserError
from cluster.security import load_client
from cluster.web import GatewayConfig, run_gateway
from cluster.web.security import new_token

if TYPE_CHECKING:
    from cluster.web import GatewayConfig

NAME = "web"
HELP = "browser gateway: serves the page and bridges WebSocket <-> ZeroMQ"

_TOKEN = re.compile(r"^[A-Za-z0-9_\-]{8,128}$")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--connect",
        default="tcp://127.0.0.1:5555",
        help="ZeroMQ endpoint of the service (default: %(default)s)",
    )
    parser.add_argument("--port", type=int, default=8080, help="HTTP port (0 = any free one)")
    parser.add_argument(
        "--host",
        default="127.0.0.1",
        help="address to listen on (default loopback: %(default)s)",
    )
    parser.add_argument(
        "--token",
        default=None,
        help="WebSocket token (default: a random one per launch, printed in the URL)",
    )
    parser.add_argument("--quality", type=int, default=90, help="JPEG quality of still frames")
    parser.add_argument(
        "--draft-quality",
        default="auto",
        help="JPEG quality while the user drags or edits: 1..100, or 'auto' (default: by each "
        "draft's pixel count, docs/performance.md 'Draft JPEG quality')",
    )
    parser.add_argument(
        "--timeout", type=float, default=30.0, help="seconds to wait for a host reply"
    )
    parser.add_argument("--key", default=None, help="CURVE client key (folder or .key_secret)")
    parser.add_argument("--server-key", default=None, help="the server's public CURVE key file")


def config_from_args(args: argparse.Namespace) -> GatewayConfig:
    """Validate the arguments and build a :class:`cluster.web.GatewayConfig`."""

    if not args.connect.startswith(("tcp://", "ipc://", "inproc://")):
        raise UserError(
            f"--connect must be a ZeroMQ endpoint like tcp://HOST:PORT, got {args.connect!r}"
        )
    if not 0 <= args.port <= 65535:
        raise UserError(f"--port must be in [0, 65535], got {args.port}")
    if not 1 <= args.quality <= 100:
        raise UserError(f"--quality must be in [1, 100], got {args.quality}")
    draft = str(args.draft_quality)
    if draft != "auto" and not (draft.isdigit() and 1 <= int(draft) <= 100):
        raise UserError(f"--draft-quality must be 'auto' or in [1, 100], got {draft!r:.40}")
    if not args.timeout > 0:
        raise UserError(f"--timeout must be positive, got {args.timeout}")
    token = args.token
    if token is not None and not _TOKEN.match(token):
        raise UserError("--token must be 8..128 characters of A-Z a-z 0-9 _ -")
    curve = None
    if args.key:
        curve = load_client(args.key, args.server_key)
    return GatewayConfig(
        connect=args.connect,
        host=args.host,
        port=args.port,
        token=token or new_token(),
        quality=args.quality,
        draft_quality=draft if draft == "auto" else int(draft),
        timeout_s=args.timeout,
        curve=curve,
    )


def run(args: argparse.Namespace) -> int:
    run_gateway(config_from_args(args))
    return 0
