"""Writes golden.json: the ROS 2 (Jazzy) wire data the adapter's tests check against, made by
code not written here.

- CDR bytes and RIHS01 type hashes: `rosbags` 0.11.9 (its ROS2_JAZZY typestore).
- Key expressions, liveliness tokens and the default QoS string: zenoh-ros2-sdk 0.1.8 (an
  independent rmw_zenoh client).
- The attachment: eclipse-zenoh's `zenoh.ext.z_serialize` (how rmw_zenoh's Jazzy attachment
  is serialised: i64 sequence number, i64 source timestamp, 16-byte gid).

All three are pinned in python/requirements.txt (rosbags and zenoh-ros2-sdk: Apache-2.0;
eclipse-zenoh: Apache-2.0 or EPL-2.0). The message definitions behind the bytes and hashes
are ROS 2 Jazzy's (common_interfaces, Apache-2.0) as rosbags carries them. Run from the
repository's root:

    target/py-venv/bin/python services/ros2/tests/data/make_golden.py > services/ros2/tests/data/golden.json
"""

import json

import numpy as np
import zenoh.ext as zext
from rosbags.typesys import Stores, get_typestore
from zenoh_ros2_sdk.entity import EndpointEntity, EntityKind, NodeEntity
from zenoh_ros2_sdk.keyexpr import endpoint_liveliness_keyexpr, node_liveliness_keyexpr, topic_keyexpr
from zenoh_ros2_sdk.qos import DEFAULT_QOS_PROFILE
from zenoh_ros2_sdk.utils import ros2_to_dds_type

store = get_typestore(Stores.ROS2_JAZZY)
T = store.types
Time = T["builtin_interfaces/msg/Time"]
Header = T["std_msgs/msg/Header"]

TYPES = [
    "sensor_msgs/msg/JointState",
    "std_msgs/msg/String",
    "geometry_msgs/msg/PointStamped",
    "std_msgs/msg/Float64MultiArray",
]


def header(sec, nanosec, frame):
    return Header(stamp=Time(sec=sec, nanosec=nanosec), frame_id=frame)


def f64(v):
    return np.array(v, dtype=np.float64)


def case(name, typename, fields, msg):
    return {"name": name, "type": typename, "fields": fields, "cdr": store.serialize_cdr(msg, typename).tobytes().hex()}


cases = []

js = dict(sec=1734567890, nanosec=123456789, frame_id="", name=["shoulder_pitch", "shoulder_roll", "shoulder_yaw", "elbow"],
          position=[0.1, -0.2, 0.3, 1.5795], velocity=[0.0, 0.5, -0.25, 1e-9], effort=[])
cases.append(case("joint_state_icub", "sensor_msgs/msg/JointState", js, T["sensor_msgs/msg/JointState"](
    header=header(js["sec"], js["nanosec"], js["frame_id"]), name=js["name"], position=f64(js["position"]),
    velocity=f64(js["velocity"]), effort=f64(js["effort"]))))
# Odd string lengths (padding before the next 4- and 8-byte values), a negative time, no velocities.
js2 = dict(sec=-3, nanosec=7, frame_id="root_link", name=["a", "bc", "def"], position=[1.0, 2.0, 3.0], velocity=[], effort=[4.5])
cases.append(case("joint_state_odd", "sensor_msgs/msg/JointState", js2, T["sensor_msgs/msg/JointState"](
    header=header(js2["sec"], js2["nanosec"], js2["frame_id"]), name=js2["name"], position=f64(js2["position"]),
    velocity=f64(js2["velocity"]), effort=f64(js2["effort"]))))
for n, s in [("string_json", '{"namespace":"lab","x":[1,2]}'), ("string_empty", ""), ("string_task", "hand=-0.2884,0.2777,0.1888")]:
    cases.append(case(n, "std_msgs/msg/String", {"data": s}, T["std_msgs/msg/String"](data=s)))
ps = dict(sec=12, nanosec=500000000, frame_id="root_link", x=-0.2884, y=0.2777, z=0.1888)
cases.append(case("point_stamped", "geometry_msgs/msg/PointStamped", ps, T["geometry_msgs/msg/PointStamped"](
    header=header(ps["sec"], ps["nanosec"], ps["frame_id"]), point=T["geometry_msgs/msg/Point"](x=ps["x"], y=ps["y"], z=ps["z"]))))
ps2 = dict(sec=0, nanosec=0, frame_id="", x=1.0, y=-2.0, z=0.5)
cases.append(case("point_stamped_no_frame", "geometry_msgs/msg/PointStamped", ps2, T["geometry_msgs/msg/PointStamped"](
    header=header(0, 0, ""), point=T["geometry_msgs/msg/Point"](x=1.0, y=-2.0, z=0.5))))
Dim = T["std_msgs/msg/MultiArrayDimension"]
Layout = T["std_msgs/msg/MultiArrayLayout"]
fa = dict(dims=[], data_offset=0, data=[0.1, -0.2, 0.3, 1.5])
cases.append(case("float64_multi_array", "std_msgs/msg/Float64MultiArray", fa, T["std_msgs/msg/Float64MultiArray"](
    layout=Layout(dim=[], data_offset=0), data=f64(fa["data"]))))
fa2 = dict(dims=[{"label": "joints", "size": 3, "stride": 3}], data_offset=1, data=[9.0, 1.0, 2.0, 3.0])
cases.append(case("float64_multi_array_dim", "std_msgs/msg/Float64MultiArray", fa2, T["std_msgs/msg/Float64MultiArray"](
    layout=Layout(dim=[Dim(label="joints", size=3, stride=3)], data_offset=1), data=f64(fa2["data"]))))

hashes = {t: store.hash_rihs01(t) for t in TYPES}

zid = "f2c5a1b0d4e3968712345678abcdef01"
node = NodeEntity(domain_id=7, session_id=zid, node_id=0, node_name="skillfield", namespace="/")
node_ns = NodeEntity(domain_id=0, session_id=zid, node_id=3, node_name="arm_bridge", namespace="/lab/left")
qos = DEFAULT_QOS_PROFILE.encode()
keys = {
    "qos_default": qos,
    "data": [
        {"domain": 7, "topic": "/joint_states", "type": t, "key": topic_keyexpr(7, "/joint_states", ros2_to_dds_type(t), hashes[t])}
        for t in TYPES
    ] + [{"domain": 0, "topic": "/skillfield/target", "type": TYPES[2],
          "key": topic_keyexpr(0, "/skillfield/target", ros2_to_dds_type(TYPES[2]), hashes[TYPES[2]])}],
    "node": [
        {"domain": 7, "zid": zid, "node_id": 0, "name": "skillfield", "namespace": "/", "key": node_liveliness_keyexpr(node)},
        {"domain": 0, "zid": zid, "node_id": 3, "name": "arm_bridge", "namespace": "/lab/left", "key": node_liveliness_keyexpr(node_ns)},
    ],
    "endpoint": [
        {"domain": 7, "zid": zid, "node_id": 0, "entity_id": 1, "kind": "MP", "name": "skillfield", "namespace": "/",
         "topic": "/joint_states", "type": TYPES[0],
         "key": endpoint_liveliness_keyexpr(EndpointEntity(node=node, entity_id=1, kind=EntityKind.PUBLISHER, name="/joint_states",
                                                           dds_type_name=ros2_to_dds_type(TYPES[0]), type_hash=hashes[TYPES[0]], qos=qos))},
        {"domain": 0, "zid": zid, "node_id": 3, "entity_id": 9, "kind": "MS", "name": "arm_bridge", "namespace": "/lab/left",
         "topic": "/skillfield/target", "type": TYPES[2],
         "key": endpoint_liveliness_keyexpr(EndpointEntity(node=node_ns, entity_id=9, kind=EntityKind.SUBSCRIPTION, name="/skillfield/target",
                                                           dds_type_name=ros2_to_dds_type(TYPES[2]), type_hash=hashes[TYPES[2]], qos=qos))},
    ],
}

gid = bytes(range(0xA0, 0xB0))
attachments = [
    {"seq": s, "ts": ts, "gid": gid.hex(), "bytes": zext.z_serialize((zext.Int64(s), zext.Int64(ts), gid)).to_bytes().hex()}
    for s, ts in [(0, 0), (1, 1734567890123456789), (2**40 + 3, -1)]
]

print(json.dumps({
    "generated_by": "services/ros2/tests/data/make_golden.py (rosbags 0.11.9, zenoh-ros2-sdk 0.1.8, eclipse-zenoh 1.10.2)",
    "distribution": "jazzy",
    "hashes": hashes,
    "cdr": cases,
    "keys": keys,
    "attachments": attachments,
}, indent=1))
