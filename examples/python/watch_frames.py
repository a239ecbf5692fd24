"""Watches a pushswarm run from Python with the Zenoh client (eclipse-zenoh): prints each
robot's pose from every world frame. Any language with a Zenoh binding can do the same:
frames are JSON (schema: `pushswarm schema DIR` writes WorldFrame.json).

usage: python watch_frames.py --run RUN [--connect tcp/127.0.0.1:7447] [--frames N]

With a run started as `pushswarm run SCENARIO --run demo-1 --listen tcp/127.0.0.1:7447`.
"""
import argparse
import json
import threading
import time

import zenoh

p = argparse.ArgumentParser()
p.add_argument("--run", required=True, help="the run's name (the <run> of pushswarm/<run>/...)")
p.add_argument("--connect", default="tcp/127.0.0.1:7447", help="router endpoint")
p.add_argument("--frames", type=int, default=0, help="stop after this many frames (0: never)")
p.add_argument("--patience-s", type=float, default=30.0, help="how long to retry connecting")
args = p.parse_args()

config = zenoh.Config()
config.insert_json5("mode", '"client"')
config.insert_json5("connect/endpoints", json.dumps([args.connect]))
config.insert_json5("scouting/multicast/enabled", "false")

deadline = time.time() + args.patience_s
while True:
    try:
        session = zenoh.open(config)
        break
    except zenoh.ZError:
        if time.time() > deadline:
            raise
        time.sleep(0.2)

seen = 0
done = threading.Event()


def on_frame(sample):
    global seen
    frame = json.loads(sample.payload.to_bytes())
    for r in frame["robots"]:
        pose = r["pose"]
        print(f"t = {frame['time_s']:7.2f} s  robot {r['id']:2d}  x = {pose['x']:+.3f}  y = {pose['y']:+.3f}  "
              f"theta = {pose['theta']:+.3f}", flush=True)
    seen += 1
    if args.frames and seen >= args.frames:
        done.set()


sub = session.declare_subscriber(f"pushswarm/{args.run}/frame", on_frame)
try:
    done.wait() if args.frames else threading.Event().wait()
finally:
    sub.undeclare()
    session.close()
