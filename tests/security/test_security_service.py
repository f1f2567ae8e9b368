"""Who may connect: the real service with ``--keys`` (CURVE + allow-list).

A client with an allow-listed key gets frames (Python API and the client
CLI with ``--key DIR`` and ``--key FILE.key_secret --server-key FILE.key``);
a client without a key, and one with a valid but unlisted key, get nothing
(the handshake fails, no request reaches the host).
"""

from __future__ import annotations

import subprocess
import sys

import pytest

from testkit import need
from testkit.services import MPIEXEC, ROOT, Service

pytestmark = [pytest.mark.mpi, pytest.mark.gl, pytest.mark.slow, pytest.mark.timeout(180)]

VOLUME = "builtin:phantom@24"


@pytest.fixture(scope="module")
def keyed(tmp_path_factory):
    if not MPIEXEC.is_file():
        need("mpi", "no mpiexec beside this Python")
    from cluster import security

    root = tmp_path_factory.mktemp("keys")
    security.generate(root / "k", name="client")
    security.generate(root / "k", name="alice")
    security.generate(root / "other")  # valid CURVE pairs the host does not list
    cache = tmp_path_factory.mktemp("npr-cache")
    svc = Service(
        2, VOLUME, 16, extra=["--keys", str(root / "k")], env={"NPR_CLUSTER_CACHE": str(cache)}
    )
    try:
        svc.wait_ready()
        yield svc, root
    finally:
        if svc.proc.poll() is None:
            svc.stop()


def test_listed_keys_get_frames(keyed):
    from cluster import security
    from cluster.client import Client

    svc, root = keyed
    for keys in (
        security.load_client(root / "k"),
        security.load_client(root / "k" / "alice.key_secret", root / "k" / "server.key"),
    ):
        with Client(svc.address, timeout=30, keys=keys) as c:
            c.set_view({"size": [16, 12]})
            image, header = c.frame("raw")
            assert image.shape == (12, 16, 3) and header["type"] == "frame"


def test_no_key_or_unlisted_key_gets_nothing(keyed):
    from cluster import security
    from cluster.client import Client, ClientTimeout

    svc, root = keyed
    unlisted = security.load_client(root / "other" / "client.key_secret", root / "k" / "server.key")
    wrong_server = security.load_client(root / "other")  # listed? no; and the wrong server key
    with Client(svc.address, timeout=30, keys=security.load_client(root / "k")) as listed:
        before = listed.stats()
        for keys in (None, unlisted, wrong_server):
            with Client(svc.address, timeout=0.5, keys=keys) as c:
                with pytest.raises(ClientTimeout, match="CURVE") as info:
                    c.frame("raw")
            # The message names the likely cause beside "is the service running".
            hint = "needs a CURVE key too" if keys is None else "authorized folder"
            assert "is the service running" in str(info.value) and hint in str(info.value)
        # Nothing reached the host: no new client, no frame rendered for them;
        # and the listed client is still served.
        after = listed.stats()
        assert after["clients"] == before["clients"]
        assert after["frames"] == before["frames"]
        assert listed.hello()["workers"] == 2


def test_client_cli_key_options(keyed, tmp_path):
    svc, root = keyed
    cli = [sys.executable, "-m", "cluster.cli", "client", "snapshot", "--connect", svc.address]
    k = root / "k"
    cases = [
        (["--key", str(k)], 0),
        (["--key", str(k / "alice.key_secret"), "--server-key", str(k / "server.key")], 0),
        (
            [
                "--key",
                str(root / "other" / "client.key_secret"),
                "--server-key",
                str(k / "server.key"),
            ],
            2,
        ),
        ([], 2),
    ]
    for i, (extra, rc) in enumerate(cases):
        out = tmp_path / f"s{i}.png"
        r = subprocess.run(
            [*cli, *extra, "--timeout", "1" if rc else "30", "-o", str(out)],
            cwd=ROOT,
            capture_output=True,
            text=True,
            timeout=60,
        )
        assert r.returncode == rc, (extra, r.stdout, r.stderr)
        assert out.is_file() == (rc == 0)
        if rc:
            assert "within 1 s" in r.stderr and "Traceback" not in r.stderr
    r = subprocess.run(
        [*cli, "--key", str(tmp_path / "missing"), "-o", str(tmp_path / "x.png")],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert r.returncode == 2 and "not found" in r.stderr
