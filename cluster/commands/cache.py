"""``npr-cluster cache list | clear``: the prepared volumes in the cache folder.

The folder is ``$NPR_CLUSTER_CACHE`` (default ``~/.cache/npr-cluster``); its
size cap is ``$NPR_CLUSTER_CACHE_MAX`` (default 10 GiB), applied after each
preparation by removing the least recently used files
(:mod:`cluster.volume.cachefiles`).
"""

from __future__ import annotations

import argparse
import time

from cluster.errors import UserError
from cluster.volume.cachefiles import (
    DEFAULT_MAX_BYTES,
    MAX_ENV,
    Entry,
    cache_dir,
    check_writable,
    clear,
    entries,
    evict,
    human,
    leftovers,
    max_bytes,
    parse_duration,
    parse_size,
)

NAME = "cache"
HELP = "list or clear the prepared volumes in the cache folder"


def add_arguments(p: argparse.ArgumentParser) -> None:
    sub = p.add_subparsers(dest="action", metavar="ACTION", required=True)
    sub.add_parser(
        "list",
        help="what is cached, how big, last used",
        description="what is cached, how big, last used",
    )
    c = sub.add_parser(
        "clear",
        help="remove cached files (all, or those not used lately); files in use stay",
        description="remove cached files (all, or those not used lately); files in use stay",
    )
    c.add_argument(
        "--older-than",
        metavar="D",
        help="only files last used more than D ago (7d, 12h, 30m, 45s, 2w)",
    )
    c.add_argument(
        "--max-size",
        metavar="SIZE",
        help=f"instead: remove the least recently used files until the folder holds at most "
        f"SIZE (10G, 500M); the automatic cap is ${MAX_ENV} (default {human(DEFAULT_MAX_BYTES)})",
    )


def _ago(t: float, now: float) -> str:
    s = max(0.0, now - t)
    for unit, n in (("d", 86400), ("h", 3600), ("min", 60)):
        if s >= n:
            return f"{s / n:.0f} {unit} ago"
    return "just now"


def _line(e: Entry, now: float) -> str:
    when = time.strftime("%Y-%m-%d %H:%M", time.localtime(e.last_used))
    mark = "  [in use]" if e.in_use else ""
    head = f"  {human(e.size):>9}  {when} ({_ago(e.last_used, now)})  {e.what}{mark}"
    return f"{head}\n    {e.path.name}"


def _list() -> int:
    folder = cache_dir()
    if folder.exists() and not folder.is_dir():
        check_writable(folder)  # one line: not a folder
    files = entries(folder)
    cap = max_bytes()
    limit = "no cap" if cap is None else f"cap {human(cap)}"
    total = sum(e.size for e in files)
    state = "" if folder.is_dir() else " (does not exist yet)"
    print(f"cache folder {folder}{state}: {len(files)} prepared files, {human(total)} ({limit})")
    now = time.time()
    for e in reversed(files):  # most recently used first
        print(_line(e, now))
    rest = leftovers(folder)
    if rest:
        print(f"  {len(rest)} leftover lock or temporary files (cache clear removes them)")
    return 0


def _clear(args: argparse.Namespace) -> int:
    folder = cache_dir()
    check_writable(folder)
    if args.max_size is not None:
        if args.older_than is not None:
            raise UserError("give --older-than or --max-size, not both")
        cap = parse_size(args.max_size, "--max-size")
        removed = evict(cap, folder=folder, quiet=True)
        busy: list[Entry] = []
    else:
        older = None if args.older_than is None else parse_duration(args.older_than, "--older-than")
        removed, busy = clear(older, folder)
    freed = sum(e.size for e in removed)
    print(f"npr-cluster cache: removed {len(removed)} files ({human(freed)}) from {folder}")
    for e in removed:
        print(f"  removed {e.path.name}: {e.what}")
    for e in busy:
        print(f"  kept {e.path.name}: in use")
    return 0


def run(args: argparse.Namespace) -> int:
    if args.action == "list":
        return _list()
    return _clear(args)
