"""``npr-cluster launch [VOLUME] --workers P``: mpiexec + serve (+ web) in one go.

Starts ``mpiexec -n P+1 python -m cluster.cli serve ...`` in its own process
group, with a fair ``LP_NUM_THREADS`` per rank, prints the address, and on
Ctrl-C / SIGTERM asks the service to stop (mpiexec forwards the signal to the
ranks; the host broadcasts shutdown to the workers) and waits for every rank
to exit, killing the group only if it does not within a grace period.

The web page's URL is printed once the host answers (its front is bound
before it prepares the volume, so the page shows the start-up's progress);
the host prints the same states on the terminal. The service and the gateway
end with this command however it ends, SIGKILL included
(:class:`cluster.service.job.OwnerPipe`); ``--detach`` leaves them running
instead and returns once the host answers.
"""

from __future__ import annotations

import argparse
import secrets
import signal
import socket
import subprocess
import sys
import time
from typing import Any

from cluster.client import Client, ClientError, ClientTimeout
from cluster.commands.prep import add_brick_arguments
from cluster.commands.serve import PREPARED_NOTE, add_bricks_argument
from cluster.compositing import STRATEGIES
from cluster.errors import UserError
from cluster.host.policy import DEFAULT_FPS
from cluster.protocol.messages import DEFAULT_BIND
from cluster.security import load_client
from cluster.service.job import OwnerPipe, stop_group
from cluster.service.launch import GRACE_S, hostfile_options, serve_flags, service_command
from cluster.service.options import BACKENDS, DEFAULT_PREFETCH, ServeOptions

NAME = "launch"
HELP = "start mpiexec with the service (rank 0 host + P workers), optionally the web gateway"
DEFAULT_VOLUME = "builtin:phantom"


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("volume", nargs="?", default=DEFAULT_VOLUME, help="default builtin:phantom")
    p.add_argument("--workers", "-P", type=int, required=True, help="rendering ranks P >= 1")
    p.add_argument("--bind", default=DEFAULT_BIND, help=f"endpoint (default {DEFAULT_BIND})")
    p.add_argument("--web", type=int, metavar="PORT", help="also start the browser gateway")
    p.add_argument("--mpiexec", help="mpiexec to use (default: the one next to this Python)")
    p.add_argument("--hostfile", metavar="FILE", help="hosts to run the ranks on (mpiexec -f)")
    p.add_argument(
        "--launcher-exec", metavar="CMD", help="run CMD instead of ssh to start remote ranks"
    )
    p.add_argument("--strategy", default="binary-swap", choices=list(STRATEGIES))
    add_brick_arguments(p, PREPARED_NOTE)
    add_bricks_argument(p)
    p.add_argument("--log", metavar="FILE", help="per-frame JSON lines (passed to serve)")
    p.add_argument("--style", help="initial style: S.json or preset:NAME")
    p.add_argument("--view", help="initial view: V.json")
    p.add_argument("--keys", metavar="DIR", help="CURVE key folder (serve and web)")
    p.add_argument("--insecure", action="store_true", help="see serve --insecure")
    p.add_argument("--state", metavar="FILE", help="save/resume view + style (see serve --state)")
    p.add_argument("--frame-timeout", type=float, metavar="S", help="see serve --frame-timeout")
    p.add_argument(
        "--backend", default="auto", choices=BACKENDS, help="see serve --backend (default auto)"
    )
    p.add_argument(
        "--prefetch",
        type=int,
        default=DEFAULT_PREFETCH,
        metavar="N",
        help=f"see serve --prefetch (default {DEFAULT_PREFETCH})",
    )
    p.add_argument("--draft-levels", action="store_true", help="see serve --draft-levels")
    p.add_argument(
        "--detach",
        action="store_true",
        help="leave the service (and gateway) running after this command exits; "
        "by default they stop when it stops, however it stops",
    )
    p.add_argument(
        "--interactive-fps",
        type=float,
        default=DEFAULT_FPS,
        metavar="F",
        help=f"see serve --interactive-fps (default {DEFAULT_FPS:g})",
    )


def serve_options(args: argparse.Namespace) -> list[str]:
    """The ``serve`` options after VOLUME and ``--bind`` that launch passes on."""
    return serve_flags(ServeOptions.from_namespace(args))


def run(args: argparse.Namespace) -> int:
    if args.web is not None and not 0 <= args.web <= 65535:
        raise UserError(f"--web must be a port in [0, 65535], got {args.web}")
    opts = ServeOptions.from_namespace(args)
    hosts = hostfile_options(args.hostfile, args.launcher_exec)
    cmd, env, address = service_command(opts, args.workers, args.mpiexec, mpi_options=hosts)
    print(
        f"npr-cluster launch: {args.workers} workers (LP_NUM_THREADS={env['LP_NUM_THREADS']}), "
        f"service at {address}",
        flush=True,
    )
    procs: dict[str, subprocess.Popen[Any]] = {}
    stop: list[int] = []
    owner = None if args.detach else OwnerPipe()

    def on_signal(signum: int, frame: Any) -> None:
        stop.append(signum)

    old = {sig: signal.signal(sig, on_signal) for sig in (signal.SIGINT, signal.SIGTERM)}
    try:
        procs["service"] = _start(cmd, env, owner)
        url, port = _start_web(args, address, procs, owner) if args.web is not None else ("", 0)
        _wait_answers(procs, address, port, args, stop)
        if url:
            print(f"npr-cluster launch: web page at {url}", flush=True)
        if args.detach:
            pids = ", ".join(f"{name} {p.pid}" for name, p in procs.items())
            print(
                f"npr-cluster launch: detached ({pids}); stop with kill -TERM PID",
                flush=True,
            )
            return 0
        return _supervise(procs, stop)
    finally:
        for sig, handler in old.items():
            signal.signal(sig, handler)
        if not args.detach:
            for proc in procs.values():
                stop_group(proc, GRACE_S, kill_wait_s=None)
        if owner is not None:
            owner.close()


def _start(cmd: list[str], env: dict[str, str] | None, owner: OwnerPipe | None) -> Any:
    """``cmd`` in a session of its own; under the owner watcher unless detached."""
    if owner is None:
        return subprocess.Popen(cmd, env=env, start_new_session=True)
    return subprocess.Popen(
        owner.wrap(cmd), env=env, start_new_session=True, pass_fds=owner.pass_fds
    )


def _wait_answers(
    procs: dict[str, Any], address: str, port: int, args: argparse.Namespace, stop: list[int]
) -> None:
    """Until the host answers (any status) and the gateway accepts connections.

    Returns early when a process exits or a signal arrives (the supervisor
    reports it). The host's front is bound before it prepares anything, so
    this takes seconds, not the whole start-up.
    """
    try:
        keys = load_client(args.keys) if args.keys else None
    except UserError:
        return  # the gateway will say what is wrong with the keys
    service = procs["service"]
    with Client(address, timeout=0.5, keys=keys) as client:
        while not stop and service.poll() is None:
            try:
                client.hello()
                break
            except ClientTimeout:
                continue
            except ClientError:
                break
    web = procs.get("web")
    while web is not None and not stop and web.poll() is None:
        with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
            s.settimeout(0.5)
            if s.connect_ex(("127.0.0.1", port)) == 0:
                return
        time.sleep(0.1)


def _start_web(
    args: argparse.Namespace, address: str, procs: dict[str, Any], owner: OwnerPipe | None
) -> tuple[str, int]:
    """Start the gateway; the page's URL and port."""
    token = secrets.token_urlsafe(18)
    port = args.web
    if port == 0:  # pick one now so the printed URL is the real one
        with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
            s.bind(("127.0.0.1", 0))
            port = s.getsockname()[1]
    cmd = [sys.executable, "-m", "cluster.cli", "web", "--connect", address]
    cmd += ["--port", str(port), "--token", token]
    if args.keys:
        cmd += ["--key", str(args.keys)]
    procs["web"] = _start(cmd, None, owner)
    return f"http://127.0.0.1:{port}/?token={token}", port


def _supervise(procs: dict[str, subprocess.Popen[Any]], stop: list[int]) -> int:
    service = procs["service"]
    while True:
        if stop:
            # mpiexec forwards SIGTERM to every rank; the host then shuts the
            # workers down and all ranks finalise.
            stopped = stop_group(service, GRACE_S, kill_wait_s=None)
            return 0 if stopped in (0, -signal.SIGTERM, 143) else stopped
        rc = service.poll()
        if rc is not None:
            if rc != 0:
                print(f"npr-cluster launch: {describe_exit(rc)}", file=sys.stderr, flush=True)
            return rc if rc > 0 else 1
        web = procs.get("web")
        if web is not None and web.poll() is not None:
            print(f"npr-cluster launch: web gateway exited ({web.returncode})", file=sys.stderr)
            procs.pop("web")
        time.sleep(0.1)


def describe_exit(rc: int) -> str:
    """One line about a service that ended with status ``rc`` (negative = signal)."""
    if rc < 0:
        try:
            name = signal.Signals(-rc).name
        except ValueError:
            name = f"signal {-rc}"
        return f"service killed by {name}"
    if rc == 2:
        return "service exited with status 2 (bad arguments or input; see the message above)"
    return f"service exited with status {rc} (a rank failed; see the messages above)"
