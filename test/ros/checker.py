#!/usr/bin/python3
"""Records what feeler_node publishes: every contact (stamp, x, y, z, cov),
the diagnostics, pose and map message counts. Writes OUT/contacts.csv and
OUT/checker.json when shut down (SIGINT/SIGTERM); SIGUSR1 marks the end of
phase A (counts.phase_a_contacts)."""
import json
import os
import signal
import struct
import sys
import threading

import genpy.dynamic
import rospy
from geometry_msgs.msg import PoseWithCovarianceStamped
from sensor_msgs.msg import PointCloud2
from std_msgs.msg import Float64MultiArray

out = sys.argv[1]
node = sys.argv[2] if len(sys.argv) > 2 else "/feeler_node"
lock = threading.Lock()
contacts = []
diag = []
counts = {"pose": 0, "wall": 0, "map": 0, "map_width": 0, "pose_cov_ok": 0}


def fields(msg):
    return {f.name: (f.offset, f.datatype) for f in msg.fields}


def on_contacts(msg):
    f = fields(msg)
    fmt = {8: "<d", 7: "<f", 5: "<i", 6: "<I"}
    rows = []
    for i in range(msg.width):
        base = i * msg.point_step
        row = [msg.header.stamp.to_nsec()]
        for name in ("x", "y", "z", "cov_xx", "cov_xy", "cov_xz", "cov_yy", "cov_yz",
                     "cov_zz", "tap", "flags"):
            off, dt = f[name]
            row.append(struct.unpack_from(fmt[dt], msg.data, base + off)[0])
        rows.append(row)
    with lock:
        contacts.extend(rows)


# Debian ships no Python module for diagnostic_msgs: its classes are made
# from the definition the publisher sends in the connection header.
diag_class = None


def on_diag(raw):
    global diag_class
    if diag_class is None:
        h = raw._connection_header
        diag_class = genpy.dynamic.generate_dynamic(h["type"], h["message_definition"])[h["type"]]
    msg = diag_class().deserialize(raw._buff)
    for st in msg.status:
        if st.name.startswith("feeler_node"):
            with lock:
                diag.append({"level": int.from_bytes(st.level, "little")
                             if isinstance(st.level, bytes) else int(st.level),
                             "message": st.message,
                             "values": {kv.key: kv.value for kv in st.values}})


def on_pose(msg):
    with lock:
        counts["pose"] += 1
        c = msg.pose.covariance
        if all(c[7 * i] > 0 for i in range(6)):
            counts["pose_cov_ok"] += 1


def on_wall(msg):
    with lock:
        counts["wall"] += 1


def on_map(msg):
    with lock:
        counts["map"] += 1
        counts["map_width"] = msg.width


def write():
    with lock:
        with open(os.path.join(out, "contacts.csv"), "w") as fh:
            fh.write("stamp_ns,x,y,z,cxx,cxy,cxz,cyy,cyz,czz,tap,flags\n")
            for r in contacts:
                fh.write(",".join(repr(v) for v in r) + "\n")
        with open(os.path.join(out, "checker.json"), "w") as fh:
            json.dump({"counts": counts, "diagnostics": diag}, fh)


rospy.init_node("feeler_checker", disable_signals=True)
rospy.Subscriber(node + "/contacts", PointCloud2, on_contacts, queue_size=1000,
                 tcp_nodelay=True)
rospy.Subscriber("/diagnostics", rospy.AnyMsg, on_diag, queue_size=100)
rospy.Subscriber(node + "/pose", PoseWithCovarianceStamped, on_pose, queue_size=100)
rospy.Subscriber(node + "/wall", Float64MultiArray, on_wall, queue_size=1000)
rospy.Subscriber(node + "/map", PointCloud2, on_map, queue_size=10)
done = threading.Event()
signal.signal(signal.SIGINT, lambda *a: done.set())
signal.signal(signal.SIGTERM, lambda *a: done.set())


def mark(*_):
    """SIGUSR1: the end of phase A."""
    with lock:
        counts["phase_a_contacts"] = len(contacts)


signal.signal(signal.SIGUSR1, mark)
open(os.path.join(out, "checker.ready"), "w").close()
while not done.wait(0.1):
    pass
write()
rospy.signal_shutdown("done")
