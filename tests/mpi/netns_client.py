"""A client run inside a namespace by tests/test_netns_cluster.py.

    python netns_client.py ADDRESS [--keys DIR --out FRAMES.npz --view V.json...]

With keys: sets the tests' feature style, then each view, and saves every raw frame with the
view the host answered; prints ``RESULT {json}``. Without keys it expects to
be refused (CURVE: no reply) and prints the error it got.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from cluster import security
from cluster.client import Client, ClientTimeout
from testkit.services import feature_style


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
