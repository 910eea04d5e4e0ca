#!/usr/bin/env python3
"""Print the poses a running nadir publishes (nadir run --publish, nadir fuse).

    python3 -m venv /tmp/zenoh-py && /tmp/zenoh-py/bin/pip install eclipse-zenoh==1.10.2
    /tmp/zenoh-py/bin/python examples/subscribe.py              # site "default", peer mode
    /tmp/zenoh-py/bin/python examples/subscribe.py --site lab --config client.json5

Each pose line (the JSON of markers.md) arrives on nadir/<site>/pose/<id>;
this prints one line per pose: time, id, x, y in metres, heading in degrees.
eclipse-zenoh is pinned to the version nadir is built with (1.10.2).
"""

import argparse
import json
import math
import queue
import sys

import zenoh


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--site", default="default", help="the site (nadir --site)")
    parser.add_argument("--config", help="a zenoh configuration file (JSON5)")
    parser.add_argument("--count", type=int, help="stop after this many poses")
    parser.add_argument("--timeout", type=float, help="stop after this many seconds without a pose")
    args = parser.parse_args()

    config = zenoh.Config.from_file(args.config) if args.config else zenoh.Config()
    poses: "queue.Queue[bytes]" = queue.Queue()
    with zenoh.open(config) as session:
        key = f"nadir/{args.site}/pose/*"
        subscriber = session.declare_subscriber(key, lambda sample: poses.put(sample.payload.to_bytes()))
        printed = 0
        while args.count is None or printed < args.count:
            try:
                line = json.loads(poses.get(timeout=args.timeout))
            except queue.Empty:
                print(f"no pose on {key} for {args.timeout} s", file=sys.stderr)
                return 1
            heading = line["heading"]
            heading = "-" if heading is None else f"{math.degrees(heading):7.2f} deg"
            print(f"t {line['t']:.3f}  {line['id'] or 'track-' + str(line['track'])}"
                  f"  x {line['x']:.4f} m  y {line['y']:.4f} m  heading {heading}", flush=True)
            printed += 1
        subscriber.undeclare()
    return 0


if __name__ == "__main__":
    sys.exit(main())
