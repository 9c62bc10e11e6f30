"""A small ROS 2 robot on zenoh-ros2-sdk (no ROS installed): a forward position controller
and a joint state publisher, as ros2_control would offer them.

It publishes `/joint_states` (sensor_msgs/msg/JointState) at `--rate` and moves each joint
toward the newest command on `/<controller>/commands` (std_msgs/msg/Float64MultiArray, one
value per joint in `--joints` order) at most at `--max-velocity`. `skillfield ros2 --body`
(or a system file's `[ros2] body = true`) drives it:

    python python/examples/ros2_robot.py --port 7447 \\
        --joints shoulder_pitch,shoulder_roll,shoulder_yaw,elbow --initial=-0.5,0.8,0.3,1.2

The SDK gets rosbags' Jazzy typestore, so it needs no network. On exit it prints one JSON
line: states published, commands taken and refused, seconds and the rate achieved.
"""

import argparse
import json
import math
import signal
import threading
import time

from rosbags.typesys import Stores, get_typestore
from zenoh_ros2_sdk import ROS2Publisher, ROS2Subscriber
from zenoh_ros2_sdk.session import ZenohSession

JAZZY = get_typestore(Stores.ROS2_JAZZY)
JOINT_STATE = "sensor_msgs/msg/JointState"
FLOAT64_MULTI_ARRAY = "std_msgs/msg/Float64MultiArray"


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--host", default="127.0.0.1")
    p.add_argument("--port", type=int, required=True, help="the zenoh endpoint to connect to (the adapter's --listen)")
    p.add_argument("--domain", type=int, default=None, help="ROS domain (default $ROS_DOMAIN_ID, else 0)")
    p.add_argument("--joints", required=True, help="joint names, comma-separated, in the controller's order")
    p.add_argument("--initial", default=None, help="initial positions (rad), comma-separated (default 0)")
    p.add_argument("--rate", type=float, default=500.0, help="joint states per second")
    p.add_argument("--max-velocity", type=float, default=3.0, help="rad/s")
    p.add_argument("--controller", default="forward_position_controller")
    p.add_argument("--duration", type=float, default=600.0, help="stop after this many seconds")
    p.add_argument("--names", default=None, help="publish these names instead of --joints (a misconfigured robot)")
    p.add_argument("--nan-after", type=int, default=None,
                   help="publish NaN as the first joint's position from this state on (a broken encoder)")
    a = p.parse_args()

    joints = a.joints.split(",")
    names = a.names.split(",") if a.names else joints
    q = [float(v) for v in a.initial.split(",")] if a.initial else [0.0] * len(joints)
    if len(q) != len(joints):
        p.error(f"--initial: {len(q)} values for {len(joints)} joints")

    session = ZenohSession.get_instance(a.host, a.port)
    session.store = JAZZY
    for t in (JOINT_STATE, FLOAT64_MULTI_ARRAY):
        session._registered_types[t] = t
    kw = dict(router_ip=a.host, router_port=a.port, domain_id=a.domain)

    lock = threading.Lock()
    command = [None]
    counts = {"states": 0, "commands": 0, "refused": 0, "commands_after_nan": 0}
    nan_since = [None]

    def on_command(msg):
        data = [float(v) for v in msg.data]
        with lock:
            # A command that left before the first NaN state may still arrive just after it.
            if nan_since[0] is not None and time.monotonic() - nan_since[0] > 0.1:
                counts["commands_after_nan"] += 1
            if len(data) != len(joints) or not all(math.isfinite(v) for v in data):
                counts["refused"] += 1
                return
            command[0] = data
            counts["commands"] += 1

    sub = ROS2Subscriber(topic=f"/{a.controller}/commands", msg_type=FLOAT64_MULTI_ARRAY, callback=on_command,
                         type_hash=JAZZY.hash_rihs01(FLOAT64_MULTI_ARRAY), node_name="sdk_robot", **kw)
    pub = ROS2Publisher(topic="/joint_states", msg_type=JOINT_STATE, type_hash=JAZZY.hash_rihs01(JOINT_STATE),
                        node_name="sdk_robot", **kw)
    T = JAZZY.types
    stop = threading.Event()
    signal.signal(signal.SIGTERM, lambda *_: stop.set())
    signal.signal(signal.SIGINT, lambda *_: stop.set())
    period = 1.0 / a.rate
    step = a.max_velocity * period
    began = time.monotonic()
    end = began + a.duration
    next_t = time.monotonic()
    import numpy as np

    while not stop.is_set() and time.monotonic() < end:
        with lock:
            target = command[0]
        qd = [0.0] * len(q)
        if target is not None:
            for i, t in enumerate(target):
                d = max(-step, min(step, t - q[i]))
                q[i] += d
                qd[i] = d / period
        now = time.time_ns()
        position = list(q)
        if a.nan_after is not None and counts["states"] >= a.nan_after:
            position[0] = math.nan
            if nan_since[0] is None:
                with lock:
                    nan_since[0] = time.monotonic()
        pub.publish(
            header=T["std_msgs/msg/Header"](stamp=T["builtin_interfaces/msg/Time"](sec=now // 10**9, nanosec=now % 10**9),
                                            frame_id=""),
            name=names, position=np.array(position, dtype=np.float64), velocity=np.array(qd, dtype=np.float64),
            effort=np.array([], dtype=np.float64))
        counts["states"] += 1
        next_t += period
        delay = next_t - time.monotonic()
        if delay > 0:
            time.sleep(delay)
        elif delay < -10 * period:
            next_t = time.monotonic()
    seconds = time.monotonic() - began
    sub.close()
    pub.close()
    session.close()
    counts["seconds"] = round(seconds, 2)
    counts["rate_hz"] = round(counts["states"] / seconds, 1) if seconds > 0 else 0.0
    print(json.dumps(counts), flush=True)


if __name__ == "__main__":
    main()
