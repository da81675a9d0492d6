#!/usr/bin/env python3
"""Simulated SlimeVR trackers, for trying `robustcap serve --slimevr-port` without hardware.

    scripts/slimevr_trackers.py --port 6969 [--trackers 6] [--seconds 60] [--sensors-out sensors.json]
                                [--calibration-out calib.json]

Each tracker behaves as the SlimeVR tracker firmware does (SlimeVR-Tracker-ESP, network/connection.cpp):
it sends its handshake every 0.2 s until the server answers "Hey OVR =D 5", its sensor info until it
is acknowledged, answers heartbeats and echoes pings, and streams rotation data (packet 17) and
acceleration (4) at 60 Hz, with battery (12) and signal strength (19) once a second. The trackers
stand for the six sites in IMU order (left forearm, right forearm, left lower leg, right lower leg,
head, pelvis), each swinging a little about a T-pose.

--sensors-out writes the sensors file that puts tracker k on site k (serve --sensors); with
--calibration-out, a calibration that matches the simulated rig (its inertial frame Z up, the body
facing the camera's -z, every sensor aligned with its bone; serve --calibration), so that the
viewer draws the body at once. The full-featured simulator the tests use is
tests/live/slimevr_tracker_sim.h.
"""
import argparse
import json
import math
import socket
import struct
import time

SITES = ["left_forearm", "right_forearm", "left_lower_leg", "right_lower_leg", "head", "pelvis"]


def quat_multiply(a, b):
    w1, x1, y1, z1 = a
    w2, x2, y2, z2 = b
    return (w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2, w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
            w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2, w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2)


def about(axis, angle):
    s = math.sin(angle / 2)
    return (math.cos(angle / 2), axis[0] * s, axis[1] * s, axis[2] * s)


# inertial_R_model of the simulated rig: the model's Y up is the inertial Z, its Z is inertial -Y.
INERTIAL_Q_MODEL = about((1, 0, 0), math.pi / 2)


def mac(k):
    return bytes([0x02, 0x5E, 0x00, 0x00, 0x00, k + 1])


def sensor_id(k):
    return ":".join("%02X" % b for b in mac(k)) + "/0"


def handshake(k):
    return (struct.pack(">IQ7i", 3, 0, 4, 10, 2, 0, 0, 0, 19) + bytes([5]) + b"0.5.3" + mac(k) + bytes([0]))


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--host", default="127.0.0.1", help="the server's address")
    ap.add_argument("--port", type=int, default=6969, help="serve --slimevr-port")
    ap.add_argument("--trackers", type=int, default=6, choices=range(1, 7))
    ap.add_argument("--seconds", type=float, default=60.0)
    ap.add_argument("--sensors-out", help="write the sensors file (tracker k on site k)")
    ap.add_argument("--calibration-out", help="write a calibration that matches the simulated rig")
    args = ap.parse_args()

    if args.sensors_out:
        with open(args.sensors_out, "w") as f:
            json.dump({"format": "robustcap-sensors", "version": 1,
                       "sensors": [{"source": "slimevr", "id": sensor_id(k), "site": SITES[k]}
                                   for k in range(args.trackers)]}, f, indent=1)
    if args.calibration_out:
        eye = [[1, 0, 0], [0, 1, 0], [0, 0, 1]]
        with open(args.calibration_out, "w") as f:
            json.dump({"format": "robustcap-calibration", "version": 1, "pose": "t-pose",
                       "model_R_inertial": [[1, 0, 0], [0, 0, 1], [0, -1, 0]],
                       "camera_R_inertial": [[1, 0, 0], [0, 0, -1], [0, 1, 0]], "subtract_acc_offset": False,
                       "imus": [{"name": s, "sensor_R_bone": eye, "acc_offset_camera": [0, 0, 0], "residual_deg": 0}
                                for s in SITES]}, f, indent=1)

    server = (args.host, args.port)
    trackers = []
    for k in range(args.trackers):
        s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        s.bind(("0.0.0.0", 0))
        s.setblocking(False)
        trackers.append({"socket": s, "connected": False, "acked": False, "number": 1})

    def send(t, payload_type, fmt, *values):
        t["socket"].sendto(struct.pack(">IQ" + fmt, payload_type, t["number"], *values), server)
        t["number"] += 1

    start = time.monotonic()
    next_frame = start
    next_search = start
    while time.monotonic() - start < args.seconds:
        now = time.monotonic()
        for k, t in enumerate(trackers):
            try:
                while True:
                    data, _ = t["socket"].recvfrom(2048)
                    if not t["connected"]:
                        if data[0] == 3 and data[1:13] == b"Hey OVR =D 5":
                            t["connected"] = True
                            print("tracker %d connected" % k, flush=True)
                    elif len(data) >= 4 and data[3] == 1:      # heartbeat
                        send(t, 0, "")
                    elif len(data) >= 4 and data[3] == 10:     # ping: echoed whole
                        t["socket"].sendto(data, server)
                    elif len(data) >= 6 and data[3] == 15:     # sensor info acknowledged
                        t["acked"] = True
            except BlockingIOError:
                pass
            if not t["connected"] and now >= next_search:
                t["socket"].sendto(handshake(k), server)
            elif t["connected"] and not t["acked"] and now >= next_search:
                send(t, 15, "BBB", 0, 1, 10)
        if now >= next_search:
            next_search = now + 0.2
        if now >= next_frame:
            next_frame += 1 / 60
            s = now - start
            for k, t in enumerate(trackers):
                if not t["connected"]:
                    continue
                swing = about((1, 0, 0) if k >= 2 else (0, 1, 0), 0.35 * math.sin(2 * math.pi * 0.7 * s + 1.3 * k))
                q = quat_multiply(INERTIAL_Q_MODEL, swing)
                send(t, 17, "BB4fB", 0, 1, q[1], q[2], q[3], q[0], 3)
                send(t, 4, "3fB", 0.2 * math.sin(s), 0.0, 0.0, 0)
                if int(s * 60) % 60 == k:
                    send(t, 12, "2f", 3.9, 0.6 + 0.05 * k)
                    send(t, 19, "Bb", 255, -48 - k)
        time.sleep(0.001)


if __name__ == "__main__":
    main()
