"""CURVE keys: generation, loading, allow-list, and the loopback bind rule."""

from __future__ import annotations

import pytest
import zmq
import zmq.auth

from cluster import security
from cluster.cli import main
from cluster.errors import UserError


def test_generate_makes_pairs_and_allow_list(tmp_path):
    made = security.generate(tmp_path / "k")
    assert set(made) == {"server", "client"}
    server = security.load_server(tmp_path / "k")
    client = security.load_client(tmp_path / "k")
    assert len(server.public) == 40 and len(client.public) == 40
    assert client.server_public == server.public
    assert (tmp_path / "k" / "authorized" / "client.key").is_file()
    assert (tmp_path / "k" / "client.key_secret").stat().st_mode & 0o077 == 0


def test_secret_files_are_created_private_not_made_private_later(tmp_path, monkeypatch):
    """Even under umask 0 and with chmod unavailable, no secret is ever readable by others."""
    import os
    from pathlib import Path

    def no_chmod(*args, **kwargs):
        raise AssertionError("secret made private after the fact")

    monkeypatch.setattr(os, "chmod", no_chmod)
    monkeypatch.setattr(Path, "chmod", no_chmod)
    old = os.umask(0)
    try:
        security.generate(tmp_path / "k")
    finally:
        os.umask(old)
    for name in ("server", "client"):
        assert (tmp_path / "k" / f"{name}.key_secret").stat().st_mode & 0o777 == 0o600
        assert (tmp_path / "k" / f"{name}.key").stat().st_mode & 0o777 == 0o644
    # The files are the certificates zmq reads.
    public, secret = zmq.auth.load_certificate(tmp_path / "k" / "client.key_secret")
    assert public == security.load_client(tmp_path / "k").public and len(secret) == 40


def test_second_client_gets_own_pair(tmp_path):
    security.generate(tmp_path, name="alice")
    security.generate(tmp_path, name="bob")
    a = security.load_client(tmp_path / "alice.key_secret")
    b = security.load_client(tmp_path / "bob.key_secret")
    assert a.public != b.public and a.server_public == b.server_public
    with pytest.raises(UserError, match="already exists"):
        security.generate(tmp_path, name="bob")


def test_bad_key_files_are_user_errors(tmp_path):
    with pytest.raises(UserError, match="not found"):
        security.load_server(tmp_path)
    (tmp_path / "server.key_secret").write_text("garbage\n")
    with pytest.raises(UserError, match="server.key_secret"):
        security.load_server(tmp_path)
    security.generate(tmp_path / "ok")
    with pytest.raises(UserError, match="no secret"):
        security.load_client(tmp_path / "ok" / "client.key")


@pytest.mark.parametrize(
    ("endpoint", "loopback"),
    [
        ("tcp://127.0.0.1:5555", True),
        ("tcp://127.3.2.1:5555", True),
        ("tcp://localhost:5555", True),
        ("tcp://[::1]:5555", True),
        ("inproc://x", True),
        ("tcp://0.0.0.0:5555", False),
        ("tcp://*:5555", False),
        ("tcp://192.168.1.4:5555", False),
        ("tcp://eth0:5555", False),
    ],
)
def test_loopback_rule(endpoint, loopback):
    assert security.is_loopback_endpoint(endpoint) is loopback
    if loopback:
        security.check_bind(endpoint, None, insecure=False)
    else:
        with pytest.raises(UserError, match="--insecure"):
            security.check_bind(endpoint, None, insecure=False)
        security.check_bind(endpoint, None, insecure=True)


def test_curve_handshake_admits_only_listed_keys(tmp_path):
    """A listed client gets an answer; an unlisted key and a plain socket get nothing."""
    security.generate(tmp_path / "k")
    security.generate(tmp_path / "other")  # a valid pair the host does not list
    server_keys = security.load_server(tmp_path / "k")
    ctx = zmq.Context()
    auth = security.start_authenticator(ctx, server_keys)
    router = ctx.socket(zmq.ROUTER)
    router.linger = 0
    security.apply_server(router, server_keys)
    port = router.bind_to_random_port("tcp://127.0.0.1")
    try:

        def ask(keys, wait_ms):
            dealer = ctx.socket(zmq.DEALER)
            dealer.linger = 0
            if keys is not None:
                security.apply_client(dealer, keys)
            dealer.connect(f"tcp://127.0.0.1:{port}")
            dealer.send(b"ping")
            got = router.poll(wait_ms)
            if got:
                ident, msg = router.recv_multipart()
                router.send_multipart([ident, b"pong"])
            dealer.close()
            return bool(got)

        good = security.load_client(tmp_path / "k")
        listed_key_unknown_server = security.load_client(
            tmp_path / "other" / "client.key_secret", tmp_path / "k" / "server.key"
        )
        assert ask(good, 5000)
        # An admitted ping arrives within milliseconds of the handshake: half a
        # second of silence is a refusal.
        assert not ask(listed_key_unknown_server, 500)
        assert not ask(None, 500)
    finally:
        router.close()
        auth.stop()
        ctx.term()


def test_keys_cli(tmp_path, capsys):
    assert main(["keys", "generate", str(tmp_path / "k")]) == 0
    assert "server" in capsys.readouterr().out
    assert main(["keys", "generate", str(tmp_path / "k")]) == 2
    assert "already exists" in capsys.readouterr().err
