"""libmotioncapture (PyPI `motioncapture` 1.1, the C++ NatNet client that Crazyswarm2
uses) against a NatNet server: connects (SERVERINFO, MODELDEF), waits for a frame and
prints one JSON line with the rigid bodies it decoded (name, position, quaternion), or,
if no frame comes within WAIT seconds, {"frames": 0}.

usage: libmotioncapture_client.py SERVER_PORT WAIT_S
"""
import json
import os
import sys
import threading

import motioncapture

port, wait_s = sys.argv[1], float(sys.argv[2])


def give_up():
    print(json.dumps({"connected": True, "frames": 0}), flush=True)
    os._exit(0)


mc = motioncapture.connect("optitrack", {"hostname": "127.0.0.1", "interface_ip": "127.0.0.1", "port_command": port})
# waitForNextFrame blocks until a frame comes: a timer ends the wait.
threading.Timer(wait_s, give_up).start()
mc.waitForNextFrame()
bodies = []
for name, rb in mc.rigidBodies.items():
    p, q = rb.position, rb.rotation
    bodies.append({"name": name, "pos": [float(v) for v in p], "rot": [q.x, q.y, q.z, q.w]})
print(json.dumps({"connected": True, "frames": 1, "bodies": bodies}), flush=True)
os._exit(0)
