"""Three PyPI NatNet clients against a NatNet server: prints, as one JSON line per
client, the rigid bodies (id, position, quaternion, tracking flag) of a frame they
decoded, for tests/oracles.rs to check against the scenario.

usage: natnet_clients.py CLIENT SERVER_PORT [MULTICAST_GROUP MULTICAST_PORT]
CLIENT: natnet (natnet 0.3.0), natnetsdk (OptiTrack's sample, 4.1.1), new (new-natnet-client 4.1.2)
"""
import json
import os
import sys
import threading
import time

client, port = sys.argv[1], int(sys.argv[2])
group = sys.argv[3] if len(sys.argv) > 3 else None
group_port = int(sys.argv[4]) if len(sys.argv) > 4 else 1511
deadline = time.time() + 20
bodies = {}


def report(frame_number, rbs):
    # One write(2) for the whole line: the clients' own threads print to stdout too, and a
    # print() may be split by theirs.
    sys.stdout.flush()
    os.write(1, (json.dumps({"client": client, "frame": frame_number, "bodies": rbs}) + "\n").encode())
    os._exit(0)


if client == "natnet":
    from natnet import NatNetClient

    got = threading.Event()
    out = {}

    def on_frame(frame):
        if len(frame.rigid_bodies) and not got.is_set():
            out["frame"] = frame.prefix.frame_number
            out["bodies"] = [
                {"id": rb.id_num, "pos": list(rb.pos), "rot": list(rb.rot), "tracked": bool(rb.tracking_valid)}
                for rb in frame.rigid_bodies
            ]
            got.set()

    c = NatNetClient(server_ip_address="127.0.0.1", local_ip_address="127.0.0.1", command_port=port,
                     use_multicast=group is not None, multicast_address=group or "239.255.42.99",
                     data_port=group_port)
    c.on_data_frame_received_event.handlers.append(on_frame)
    with c:
        c.run_async()
        got.wait(timeout=15)
        c.stop_async()
    if got.is_set():
        report(out["frame"], out["bodies"])

elif client == "natnetsdk":
    from natnetsdk.NatNetClient import NatNetClient

    seen = {}

    def on_rb(rid, pos, rot):
        seen[rid] = {"id": rid, "pos": list(pos), "rot": list(rot), "tracked": True}

    c = NatNetClient()
    c.set_client_address("127.0.0.1")
    c.set_server_address("127.0.0.1")
    c.set_use_multicast(False)
    c.set_print_level(0)
    c.command_port = port
    c.rigid_body_listener = on_rb
    import contextlib
    import io

    with contextlib.redirect_stdout(io.StringIO()):
        c.run()
        while time.time() < deadline and len(seen) < int(os.environ.get("BODIES", "1")):
            time.sleep(0.05)
    if seen:
        report(None, sorted(seen.values(), key=lambda b: b["id"]))

elif client == "new":
    from new_natnet_client.Client import NatNetClient
    from new_natnet_client.NatNetTypes import NAT_Messages

    c = NatNetClient(server_address="127.0.0.1", local_ip_address="127.0.0.1", use_multicast=False,
                     command_port=port)
    # 4.1.2 sends nothing from its constructor: the CONNECT is the user's.
    c.send_request(NAT_Messages.CONNECT, "")
    while time.time() < deadline:
        m = c.MoCap
        if m is not None and m.rigid_body_data.num_rigid_bodies:
            rbs = [
                {"id": rb.id, "pos": [rb.pos.x, rb.pos.y, rb.pos.z], "rot": [rb.rot.x, rb.rot.y, rb.rot.z, rb.rot.w],
                 "tracked": bool(rb.tracking), "pitch": rb.rot.pitch}
                for rb in m.rigid_body_data.rigid_bodies
            ]
            report(m.prefix_data.frame_number, rbs)
        time.sleep(0.05)

print(json.dumps({"client": client, "error": "no frame within 20 s"}), flush=True)
os._exit(1)
