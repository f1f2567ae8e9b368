"""A client run inside a namespace by tests/test_netns_cluster.py.

    python netns_client.py ADDRESS [--keys DIR --out FRAMES.npz --view V.json...]

With keys: sets the tests' feature style, then each view, and saves every raw frame with the
view the host answered; prints ``RESULT {json}``. Without keys it expects to
be refused (CURVE: no reply) and prints the error it got.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

# Run as a script inside a namespace: tests/ (for testkit) is not on the path there.
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from cluster import security  # noqa: E402
from cluster.client import Client, ClientTimeout  # noqa: E402
from testkit.services import feature_style  # noqa: E402


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("address")
    parser.add_argument("--keys")
    parser.add_argument("--view", action="append", default=[])
    parser.add_argument("--out", type=Path)
    args = parser.parse_args()
    if args.keys is None:
        with Client(args.address, timeout=3) as client:
            try:
                client.hello()
            except ClientTimeout as exc:
                print("RESULT " + json.dumps({"refused": str(exc)}), flush=True)
                return
        print("RESULT " + json.dumps({"refused": None}), flush=True)
        return
    frames, views = {}, []
    with Client(args.address, timeout=60, keys=security.load_client(args.keys)) as client:
        client.set_style(feature_style(client.hello()["volume"]["value_range"]))
        style = client.hello()["style"]
        for i, path in enumerate(args.view):
            reply = client.set_view(json.loads(Path(path).read_text()))
            image, header = client.frame("raw")
            assert header["version"] == reply["version"]
            frames[f"frame{i}"] = image
            views.append(reply["view"])
    np.savez(args.out, **frames)
    print("RESULT " + json.dumps({"style": style, "views": views}), flush=True)


if __name__ == "__main__":
    main()
