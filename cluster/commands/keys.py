"""``npr-cluster keys generate DIR``: CURVE key pairs and the allow-list."""

from __future__ import annotations

import argparse

from cluster.security import generate

NAME = "keys"
HELP = "make ZeroMQ CURVE key pairs: a server pair and allow-listed client pairs"


def add_arguments(p: argparse.ArgumentParser) -> None:
    sub = p.add_subparsers(dest="keys_command", metavar="ACTION", required=True)
    g = sub.add_parser("generate", help="create DIR/server.key[_secret] and a client pair")
    g.add_argument("folder", help="key folder (created if missing)")
    g.add_argument("--name", default="client", help="name of the client pair (default client)")


def run(args: argparse.Namespace) -> int:
    made = generate(args.folder, name=args.name)
    for who, path in made.items():
        print(f"{who}: {path}")
    print(f"allow-list: {args.folder}/authorized (one public .key per allowed client)")
    return 0
