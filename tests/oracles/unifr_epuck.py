"""unifr-api-epuck 1.3.11 (University of Fribourg's e-puck2 client) drives a robot over
WiFi: turns on the spot at set_speed(2, -2) for about a second, stops, and prints as
JSON the step counters and sensors it decoded, for tests/oracles.rs to check.

usage: unifr_epuck.py ROBOT_IP PORT
The client connects to port 1000 only (a constant set in its constructor); for a
non-root test the socket module it uses is swapped for one that maps 1000 to PORT.
"""
import json
import socket as _socket
import sys
import time
import types

import epuck_stubs  # noqa: F401  (before the package: see its docstring)
import unifr_api_epuck.epuck.epuck_wifi as ew

ip, port = sys.argv[1], int(sys.argv[2])


class _Socket(_socket.socket):
    def connect(self, address):
        host, p = address
        return super().connect((host, port if p == 1000 else p))


shim = types.ModuleType("socket")
shim.__dict__.update(_socket.__dict__)
shim.socket = _Socket
ew.socket = shim

robot = ew.WifiEpuck(ip)  # connects and runs one go_on() (it reads the battery)
robot.init_sensors()
robot.set_speed(2, -2)  # 2 of its 7.536 rad/s = 212 of 800 steps/s
robot.go_on()
start_steps, t0 = robot.get_motors_steps(), time.time()
while time.time() - t0 < 1.0:
    robot.go_on()
    time.sleep(0.01)
steps, dt = robot.get_motors_steps(), time.time() - t0
out = {
    "start_steps": start_steps,
    "steps": steps,
    "seconds": dt,
    "prox": list(robot.get_prox()),
    "tof": robot.get_tof(),
    "battery": robot.get_battery_level(),
    "ground": list(robot.get_ground()),
}
robot.set_speed(0, 0)
for _ in range(3):
    robot.go_on()
print(json.dumps(out), flush=True)
