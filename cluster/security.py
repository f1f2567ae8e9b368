"""Who may connect: ZeroMQ CURVE key pairs and the host's allow-list.

Layout of a key folder made by ``npr-cluster keys generate DIR``::

    DIR/server.key            server public key   (give to clients)
    DIR/server.key_secret     server secret key   (stays on the host)
    DIR/client.key            a client public key
    DIR/client.key_secret     that client's secret key (give to the user)
    DIR/authorized/*.key      allow-list: public keys the host accepts

``serve --keys DIR`` loads the server secret and the allow-list; clients take
``--key DIR`` (or ``--key FILE.key_secret --server-key FILE.key``).
"""

from __future__ import annotations

import ipaddress
import os
import shutil
from dataclasses import dataclass
from pathlib import Path
from urllib.parse import urlparse

from cluster.errors import UserError


@dataclass(frozen=True)
class ServerKeys:
    public: bytes
    secret: bytes
    authorized: Path


@dataclass(frozen=True)
class ClientKeys:
    public: bytes
    secret: bytes
    server_public: bytes


def _write_certificate(path: Path, public: bytes, secret: bytes | None) -> None:
    """One ZPL certificate as ``zmq.auth.load_certificate`` reads it.

    A secret file is created with mode 0600 (``O_EXCL``), so the secret is
    never readable by others, not even between writing and a later chmod.
    """
    kind = "Secret" if secret else "Public"
    lines = [f"#   ZeroMQ CURVE {kind} Certificate (npr-cluster keys generate)", "", "metadata"]
    lines += ["curve", f'    public-key = "{public.decode()}"']
    if secret:
        lines.append(f'    secret-key = "{secret.decode()}"')
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600 if secret else 0o644)
    with os.fdopen(fd, "w", encoding="utf-8") as fh:
        fh.write("\n".join(lines) + "\n")


def _create_pair(folder: Path, name: str) -> tuple[Path, Path]:
    import zmq

    public, secret = zmq.curve_keypair()
    pub_path, sec_path = folder / f"{name}.key", folder / f"{name}.key_secret"
    _write_certificate(sec_path, public, secret)
    _write_certificate(pub_path, public, None)
    return pub_path, sec_path


def generate(folder: Path | str, name: str = "client") -> dict[str, Path]:
    """Create a server key pair (if missing), a named client pair, and allow it."""
    folder = Path(folder)
    try:
        (folder / "authorized").mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise UserError(f"cannot create key folder {folder}: {exc.strerror}") from exc
    made: dict[str, Path] = {}
    if not (folder / "server.key_secret").exists():
        _, sec = _create_pair(folder, "server")
        made["server"] = sec
    if (folder / f"{name}.key_secret").exists():
        raise UserError(f"a key named {name!r} already exists in {folder}")
    pub, sec = _create_pair(folder, name)
    shutil.copyfile(pub, folder / "authorized" / f"{name}.key")
    made[name] = sec
    return made


def _load(path: Path, want_secret: bool) -> tuple[bytes, bytes | None]:
    import zmq.auth

    if not path.is_file():
        raise UserError(f"key file {path} not found")
    try:
        public, secret = zmq.auth.load_certificate(path)
    except (ValueError, OSError) as exc:
        raise UserError(f"key file {path} is not a CURVE certificate: {exc}") from exc
    if want_secret and not secret:
        raise UserError(f"key file {path} holds no secret key (use the .key_secret file)")
    return public, secret


def load_server(folder: Path | str) -> ServerKeys:
    folder = Path(folder)
    public, secret = _load(folder / "server.key_secret", want_secret=True)
    authorized = folder / "authorized"
    if not authorized.is_dir() or not any(authorized.glob("*.key")):
        raise UserError(f"no allowed client keys in {authorized} (npr-cluster keys generate)")
    assert secret is not None
    return ServerKeys(public, secret, authorized)


def load_client(key: Path | str, server_key: Path | str | None = None) -> ClientKeys:
    """Client keys from a key folder or from a secret file + the server's public key."""
    key = Path(key)
    if key.is_dir():
        server_key = server_key or key / "server.key"
        key = key / "client.key_secret"
    if server_key is None:
        server_key = key.parent / "server.key"
    public, secret = _load(key, want_secret=True)
    server_public, _ = _load(Path(server_key), want_secret=False)
    assert secret is not None
    return ClientKeys(public, secret, server_public)


def apply_server(socket, keys: ServerKeys) -> None:
    """Make a ROUTER socket a CURVE server (call before bind)."""
    import zmq

    socket.setsockopt(zmq.CURVE_SERVER, 1)
    socket.setsockopt(zmq.CURVE_PUBLICKEY, keys.public)
    socket.setsockopt(zmq.CURVE_SECRETKEY, keys.secret)


def apply_client(socket, keys: ClientKeys) -> None:
    """Make a DEALER socket a CURVE client of the given server (call before connect)."""
    import zmq

    socket.setsockopt(zmq.CURVE_PUBLICKEY, keys.public)
    socket.setsockopt(zmq.CURVE_SECRETKEY, keys.secret)
    socket.setsockopt(zmq.CURVE_SERVERKEY, keys.server_public)


def start_authenticator(context, keys: ServerKeys):
    """ZAP handler thread that admits only allow-listed client keys. Call .stop()."""
    from zmq.auth.thread import ThreadAuthenticator

    auth = ThreadAuthenticator(context)
    auth.start()
    auth.configure_curve(domain="*", location=str(keys.authorized))
    return auth


def is_loopback_host(host: str) -> bool:
    """True for ``localhost`` and loopback addresses (127.0.0.0/8, ::1)."""
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False  # '*', interface names and host names may reach the network


def is_loopback_endpoint(endpoint: str) -> bool:
    """True for inproc/ipc endpoints and tcp endpoints on a loopback address."""
    if endpoint.startswith(("inproc://", "ipc://")):
        return True
    if not endpoint.startswith("tcp://"):
        return False
    return is_loopback_host(urlparse(endpoint).hostname or "")


def check_bind(endpoint: str, keys: ServerKeys | None, insecure: bool) -> None:
    """Refuse a network-reachable bind without CURVE unless --insecure was given."""
    if keys is None and not insecure and not is_loopback_endpoint(endpoint):
        raise UserError(
            f"refusing to bind {endpoint} without CURVE keys: it is reachable from the "
            "network; pass --keys DIR (npr-cluster keys generate DIR) or --insecure"
        )
