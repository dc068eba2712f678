"""Bags between feeler and the Python rosbag package (python3-rosbag).

Usage: bag_interop.py write-bag BAG | check-dir DIR | write-dir DIR | check-bag BAG
       bag_interop.py flip IN OUT SEED N   (copy IN with N random bytes replaced)
Each check exits 1 with a message on the first difference.
"""
import csv
import math
import os
import sys

import rosbag
import rospy
from geometry_msgs.msg import PoseStamped
from sensor_msgs.msg import Imu
from std_msgs.msg import Float64, Int32MultiArray, String

N = 500  # haptic frames (1 kHz); poses every 10, IMU every 5, motor every 20, depth every 50
T0 = 1_700_000_000_000_000_000  # an ordinary recording epoch (ns)


def t(ns):
    return rospy.Time(ns // 1_000_000_000, ns % 1_000_000_000)


def frame(i):
    return "%06d%06d250000250000250000250000%04d%04d0" % (250000 + i, 249000 + 3 * i, 3048 - i % 40, 3048)


def fail(msg):
    print("FAIL: " + msg)
    sys.exit(1)


def write_bag(path):
    with rosbag.Bag(path, "w") as bag:
        for i in range(N):
            ns = T0 + i * 1_000_000
            bag.write("/data_opencm", String(data=frame(i)), t(ns))
            if i % 20 == 0:
                bag.write("/motor_position", Int32MultiArray(data=[1600 + i, 2048 - i]), t(ns + 7))
            if i % 10 == 0:
                p = PoseStamped()
                p.header.stamp = t(ns - 4_000_000)  # mocap latency: stamp before record time
                p.header.frame_id = "world"
                p.pose.position.x, p.pose.position.y, p.pose.position.z = 0.001 * i, -1.25, -0.5
                p.pose.orientation.z, p.pose.orientation.w = math.sin(0.0005 * i), math.cos(0.0005 * i)
                bag.write("/qualisys/bluerov2/pose", p, t(ns))
            if i % 5 == 0:
                m = Imu()
                m.header.stamp = t(ns - 2_000_000)
                m.angular_velocity.z = 0.01 * i
                m.linear_acceleration.z = 9.81
                bag.write("/bluerov2/imu", m, t(ns))
            if i % 50 == 0:
                bag.write("/bluerov2/depth", Float64(data=0.5 + 0.001 * i), t(ns))
        # Damage feeler must count: a Float64 on the IMU topic (rosbag stores it under
        # the topic's Imu connection, so it fails to deserialise) and a wrong array length.
        bag.write("/bluerov2/imu", Float64(data=1.0), t(T0 + N * 1_000_000))
        bag.write("/motor_position", Int32MultiArray(data=[1, 2, 3]), t(T0 + N * 1_000_000))


def rows(path):
    with open(path, newline="") as f:
        r = list(csv.reader(f))
    return r[0], r[1:]


def check_dir(d):
    header, haptic = rows(os.path.join(d, "haptic.csv"))
    if header != ["stamp_ns", "data"] or len(haptic) != N:
        fail("haptic.csv: header %s, %d rows, expected %d" % (header, len(haptic), N))
    for i, (stamp, data) in enumerate(haptic):
        if int(stamp) != T0 + i * 1_000_000 or data != frame(i):
            fail("haptic.csv row %d: %s,%s" % (i, stamp, data))
    _, cmd = rows(os.path.join(d, "motor_cmd.csv"))
    if len(cmd) != N // 20 or cmd[3] != [str(T0 + 60 * 1_000_000 + 7), "1660", "1988"]:
        fail("motor_cmd.csv: %d rows, row 3 %s" % (len(cmd), cmd[3] if len(cmd) > 3 else None))
    _, mocap = rows(os.path.join(d, "mocap.csv"))
    if len(mocap) != N // 10:
        fail("mocap.csv: %d rows" % len(mocap))
    i = 30
    r = [float(v) for v in mocap[i // 10]]
    if int(mocap[i // 10][0]) != T0 + i * 1_000_000 - 4_000_000 or r[1] != 0.001 * i or r[2] != -1.25:
        fail("mocap.csv row %d: %s" % (i // 10, mocap[i // 10]))
    # Quaternions are normalised on reading: within a few ulp of the written one.
    if abs(r[6] - math.sin(0.0005 * i)) > 1e-15 or abs(r[7] - math.cos(0.0005 * i)) > 1e-15:
        fail("mocap.csv quaternion %s" % mocap[i // 10])
    _, imu = rows(os.path.join(d, "imu.csv"))
    if len(imu) != N // 5 or float(imu[7][3]) != 0.01 * 35 or float(imu[7][6]) != 9.81:
        fail("imu.csv: %d rows, row 7 %s" % (len(imu), imu[7] if len(imu) > 7 else None))
    _, depth = rows(os.path.join(d, "depth.csv"))
    if len(depth) != N // 50 or float(depth[2][1]) != 0.5 + 0.001 * 100:
        fail("depth.csv: %d rows" % len(depth))


def write_dir(d):
    os.makedirs(d, exist_ok=True)
    with open(os.path.join(d, "log.yaml"), "w") as f:
        f.write("format_version: 1\nsetup: mission\nmedium: water\ndescription: interop\n")
    with open(os.path.join(d, "haptic.csv"), "w") as f:
        f.write("stamp_ns,data\n")
        for i in range(N):
            f.write("%d,%s\n" % (T0 + i * 1_000_000, frame(i)))
    with open(os.path.join(d, "motor_cmd.csv"), "w") as f:
        f.write("stamp_ns,ticks1,ticks2\n")
        for i in range(0, N, 20):
            f.write("%d,%d,%d\n" % (T0 + i * 1_000_000 + 7, 1600 + i, 2048 - i))
    with open(os.path.join(d, "mocap.csv"), "w") as f:
        f.write("stamp_ns,x,y,z,qx,qy,qz,qw\n")
        for i in range(0, N, 10):
            f.write("%d,%r,-1.25,-0.5,0,0,0.6,0.8\n" % (T0 + i * 1_000_000 + 3, 0.001 * i))
    with open(os.path.join(d, "imu.csv"), "w") as f:
        f.write("stamp_ns,wx,wy,wz,ax,ay,az\n")
        for i in range(0, N, 5):
            f.write("%d,0,0,%r,0,0,9.81\n" % (T0 + i * 1_000_000 + 1, 0.01 * i))


def check_bag(path):
    want = {
        "/data_opencm": ("std_msgs/String", N),
        "/motor_position": ("std_msgs/Int32MultiArray", N // 20),
        "/qualisys/bluerov2/pose": ("geometry_msgs/PoseStamped", N // 10),
        "/bluerov2/imu": ("sensor_msgs/Imu", N // 5),
    }
    with rosbag.Bag(path) as bag:
        info = bag.get_type_and_topic_info().topics
        got = {k: (v.msg_type, v.message_count) for k, v in info.items()}
        if got != want:
            fail("topics %s, expected %s" % (got, want))
        poses = list(bag.read_messages(topics=["/qualisys/bluerov2/pose"]))
        _, p, rec = poses[5]
        if (p.header.stamp.to_nsec() != T0 + 50 * 1_000_000 + 3 or rec != p.header.stamp
                or p.header.frame_id != "world" or p.pose.position.x != 0.05
                or abs(p.pose.orientation.z - 0.6) > 1e-15):
            fail("pose 5: %s at %s" % (p, rec))
        frames = list(bag.read_messages(topics=["/data_opencm"]))
        if frames[123][1].data != frame(123) or frames[123][2].to_nsec() != T0 + 123_000_000:
            fail("frame 123: %s" % (frames[123],))
        cmds = list(bag.read_messages(topics=["/motor_position"]))
        if list(cmds[2][1].data) != [1640, 2008]:
            fail("motor 2: %s" % (cmds[2][1].data,))


def flip(src, dst, seed, n):
    import random
    b = bytearray(open(src, "rb").read())
    r = random.Random(int(seed))
    for _ in range(int(n)):
        b[r.randrange(len(b))] = r.randrange(256)
    open(dst, "wb").write(b)


if __name__ == "__main__":
    cmd, arg = sys.argv[1], sys.argv[2]
    if cmd == "flip":
        flip(*sys.argv[2:6])
        sys.exit(0)
    {"write-bag": write_bag, "check-dir": check_dir, "write-dir": write_dir,
     "check-bag": check_bag}[cmd](arg)
