"""`skillfield ros2` against zenoh-ros2-sdk 0.1.8, an rmw_zenoh client not written here.

The SDK discovers `/joint_states` through rmw_zenoh's liveliness tokens, receives it, reads
`/skillfield/status`, publishes a `PointStamped` target, and the arm reaches it; bad input
(a wrong frame, NaN, a point outside the hand field, an unknown task field, malformed CDR,
a wrong type hash) is dropped with a log line naming the topic and the publisher, and the
adapter keeps running. The SDK is given `rosbags`' Jazzy typestore, so it needs no network.
"""

import json
import math
import os
import signal
import socket
import threading
import time

import numpy as np
import pytest

from conftest import REPO, TARGET, sf, wait_for

# Pinned in python/requirements.txt: missing, the module fails rather than skips.
import zenoh_ros2_sdk as sdk
from rosbags.typesys import Stores, get_typestore
from zenoh_ros2_sdk.discovery import get_topic_info
from zenoh_ros2_sdk.session import ZenohSession

JAZZY = get_typestore(Stores.ROS2_JAZZY)
JOINT_STATE = "sensor_msgs/msg/JointState"
STRING = "std_msgs/msg/String"
POINT_STAMPED = "geometry_msgs/msg/PointStamped"
FLOAT64_MULTI_ARRAY = "std_msgs/msg/Float64MultiArray"
ICUB_JOINTS = ["shoulder_pitch", "shoulder_roll", "shoulder_yaw", "elbow"]


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def hash_of(t: str) -> str:
    """The type hash from rosbags (not from the adapter)."""
    return JAZZY.hash_rihs01(t)


class Sdk:
    """zenoh-ros2-sdk connected to the adapter's endpoint, offline (rosbags' Jazzy types)."""

    def __init__(self, port: int, domain: int):
        self.port, self.domain = port, domain
        # The SDK keeps one session per process.
        ZenohSession._instance = None
        self.session = ZenohSession.get_instance("127.0.0.1", port)
        self.session.store = JAZZY
        for t in (JOINT_STATE, STRING, POINT_STAMPED, FLOAT64_MULTI_ARRAY):
            self.session._registered_types[t] = t
        self.closing = []

    def kw(self, t):
        return dict(msg_type=t, type_hash=hash_of(t), domain_id=self.domain, router_port=self.port)

    def subscriber(self, topic, t, callback):
        s = sdk.ROS2Subscriber(topic=topic, callback=callback, **self.kw(t))
        self.closing.append(s)
        return s

    def publisher(self, topic, t):
        p = sdk.ROS2Publisher(topic=topic, **self.kw(t))
        self.closing.append(p)
        return p

    def close(self):
        for c in reversed(self.closing):
            c.close()
        self.session.close()


@pytest.fixture(scope="module")
def ros2(icub, tmp_path_factory):
    """The adapter on the launched iCub system, and the SDK connected to it."""
    from conftest import Proc

    port = free_port()
    domain = 100 + os.getpid() % 100
    log = tmp_path_factory.mktemp("ros2") / "ros2.log"
    proc = Proc(
        [os.environ["SKILLFIELD_BIN"], "ros2", "--namespace", icub.namespace, "--listen", f"tcp/127.0.0.1:{port}",
         "--domain-id", str(domain), "--duration", "600"],
        log,
    )
    try:
        wait_for("the adapter is up", lambda: "adapter up" in proc.text() or proc.p.poll() is not None, 60)
        assert proc.p.poll() is None, proc.text()
        s = Sdk(port, domain)
        try:
            yield proc, s
        finally:
            s.close()
    finally:
        proc.stop()
    assert "panicked" not in proc.text(), proc.text()


class Inbox:
    def __init__(self):
        self.items = []
        self.lock = threading.Lock()

    def __call__(self, msg):
        with self.lock:
            self.items.append(msg)

    def latest(self):
        with self.lock:
            return self.items[-1] if self.items else None

    def __len__(self):
        with self.lock:
            return len(self.items)


def header(frame=""):
    now = time.time_ns()
    T = JAZZY.types
    return T["std_msgs/msg/Header"](stamp=T["builtin_interfaces/msg/Time"](sec=now // 10**9, nanosec=now % 10**9),
                                    frame_id=frame)


def point(x, y, z):
    return JAZZY.types["geometry_msgs/msg/Point"](x=x, y=y, z=z)


def test_discovered_received_and_reaching_a_target(ros2, icub):
    proc, s = ros2
    # Discovery: the SDK's own `ros2 topic info -v` finds the adapter's publisher.
    info = wait_for("/joint_states in discovery",
                    lambda: get_topic_info("/joint_states", domain_id=s.domain, router_port=s.port, verbose=True), 20)
    assert info.topic_types == [JOINT_STATE]
    assert [(p.node_name, p.node_namespace, p.type_hash) for p in info.publishers] == [
        ("skillfield", "/", hash_of(JOINT_STATE))]
    for topic, t, subs in [("/skillfield/target", POINT_STAMPED, 1), ("/skillfield/task", STRING, 1)]:
        i = wait_for(topic, lambda: get_topic_info(topic, domain_id=s.domain, router_port=s.port), 20)
        assert i.topic_types == [t] and i.subscriber_count == subs
    joints, status = Inbox(), Inbox()
    s.subscriber("/joint_states", JOINT_STATE, joints)
    s.subscriber("/skillfield/status", STRING, status)
    wait_for("joint states arrive", lambda: len(joints) >= 50, 20)
    js = joints.latest()
    assert list(js.name) == ICUB_JOINTS
    assert len(js.position) == 4 and all(math.isfinite(v) for v in js.position)
    assert len(js.velocity) == 4
    wait_for("a status arrives", lambda: len(status) > 0, 10)
    doc = json.loads(status.latest().data)
    assert doc["namespace"] == icub.namespace
    assert [k["name"] for k in doc["skills"]] == ["reach"]
    # The base frame targets are in, as the status says (and `status --json` too).
    assert doc["base_frame"] == "base_link"
    assert json.loads(sf("status", "--json", "--namespace", icub.namespace).stdout)["base_frame"] == "base_link"
    # A target in the base frame: the arm reaches it (status and joint states both say so).
    target = s.publisher("/skillfield/target", POINT_STAMPED)
    time.sleep(0.5)
    target.publish(header=header(""), point=point(*TARGET))

    def reached():
        st = json.loads(status.latest().data)
        sim = st.get("simulator")
        if sim is None or sim["moving"]:
            return None
        err = float(np.linalg.norm(np.array(sim["hand"]) - TARGET))
        return err if err < 1e-3 else None

    err = wait_for("the arm reaches the ROS 2 target within 1 mm", reached, 30)
    assert err < 1e-3
    assert "task acknowledged" in proc.text() and "/skillfield/target" in proc.text()


def dropped_lines(proc, start):
    return [line for line in proc.text()[start:].splitlines() if "dropped a message" in line]


def test_bad_input_is_dropped_with_a_log_line_naming_topic_and_publisher(ros2):
    proc, s = ros2
    target = s.publisher("/skillfield/target", POINT_STAMPED)
    task = s.publisher("/skillfield/task", STRING)
    time.sleep(0.5)
    gid = target.publisher_gid.hex()
    cases = []

    def expect(pattern, topic, who, send):
        start = len(proc.text())
        send()
        line = wait_for(f"a log line for {pattern}",
                        lambda: next((ln for ln in dropped_lines(proc, start) if pattern in ln), None), 10)
        assert f'topic="/skillfield/{topic}"' in line, line
        assert who in line, line
        cases.append(line)

    expect("frame_id `world`", "target", gid, lambda: target.publish(header=header("world"), point=point(*TARGET)))
    expect("point.y is NaN", "target", gid, lambda: target.publish(header=header(), point=point(-0.28, math.nan, 0.18)))
    expect("outside the field's range", "target", gid, lambda: target.publish(header=header(), point=point(5, 5, 5)))
    tgid = task.publisher_gid.hex()
    expect("no running skill has a task field `elbow_pose`", "task", tgid, lambda: task.publish(data="elbow_pose=1"))
    expect("expected FIELD=v1,v2", "task", tgid, lambda: task.publish(data="hand: up"))
    # Raw zenoh (no SDK): a malformed payload and a wrong type hash on the target's key.
    raw = s.session.session
    key = f"{s.domain}/skillfield/target/geometry_msgs::msg::dds_::PointStamped_/"
    att = (1).to_bytes(8, "little") + time.time_ns().to_bytes(8, "little") + bytes([16]) + bytes(range(16))
    expect("malformed geometry_msgs/msg/PointStamped", "target", bytes(range(16)).hex(),
           lambda: raw.put(key + hash_of(POINT_STAMPED), b"\x00\x01\x00\x00\x01", attachment=att))
    wrong = "RIHS01_" + "0" * 64
    expect(f"type hash {wrong}", "target", bytes(range(16)).hex(),
           lambda: raw.put(key + wrong, bytes(JAZZY.serialize_cdr(JAZZY.types[POINT_STAMPED](
               header=header(), point=point(*TARGET)), POINT_STAMPED)), attachment=att))
    assert len(cases) == 7
    # Still running, still publishing.
    assert proc.p.poll() is None
    joints = Inbox()
    s.subscriber("/joint_states", JOINT_STATE, joints)
    wait_for("joint states still arrive", lambda: len(joints) >= 10, 10)


def test_a_task_string_sets_and_clears_the_hand_task(ros2, icub):
    proc, s = ros2
    task = s.publisher("/skillfield/task", STRING)
    time.sleep(0.5)
    with icub.client() as c:
        c.set_task("hand", TARGET)
        task.publish(data="clear hand")
        wait_for("the hand task is cleared", lambda: "hand" not in c.task_fields(), 10)
        task.publish(data="hand=%s" % ",".join(map(str, TARGET)))
        wait_for("the hand task is set", lambda: "hand" in c.task_fields(), 10)
        c.clear_task("hand")


# The body tests' ROS domain, apart from the adapter tests' 100-199 (ROS 2 domains go to 232).
BODY_DOMAIN = 200 + os.getpid() % 30


def body_system(tmp_path, port: int, domain: int, extra: str = "") -> "Path":
    """The iCub reach system with a ROS 2 robot as the body (paths made absolute)."""
    text = (REPO / "config" / "systems" / "icub_reach.toml").read_text()
    text = text.replace('"../robots/', f'"{REPO}/config/robots/').replace('"../skills/', f'"{REPO}/config/skills/')
    text += f'\n[ros2]\nlisten = ["tcp/127.0.0.1:{port}"]\ndomain_id = {domain}\nbody = true\n{extra}'
    f = tmp_path / "icub_ros2_body.toml"
    f.write_text(text)
    return f


def robot_command(port, domain, *extra):
    from conftest import EXAMPLES, python_script

    return python_script(EXAMPLES / "ros2_robot.py", "--port", port, "--domain", domain,
                         "--joints", ",".join(ICUB_JOINTS), "--initial=-0.79,1.40,0.55,0.97", "--rate", 500,
                         "--duration", 300, *extra)


def test_a_ros2_robot_as_the_body_reaches_through_it(tmp_path, procs):
    """No simulator runs: the SDK robot's joint states are the state, the arbiter's commands
    reach it through the forward position controller, and the arm reaches the target."""
    import skillfield
    from conftest import namespace_files, processes_of, unique_namespace

    port, domain = free_port(), BODY_DOMAIN
    ns = unique_namespace("ros2body")
    robot = procs(robot_command(port, domain), tmp_path / "robot.log")
    with skillfield.launch(body_system(tmp_path, port, domain), namespace=ns, timeout=900,
                           log=tmp_path / "launch.log") as system:
        with system.client() as c:
            st = wait_for("a state from the robot", lambda: (lambda s: s if s.get("simulator") else None)(c.status()), 30)
            assert [p["name"] for p in st["launcher"]["processes"]] == ["arbiter", "ros2", "reach"]
            assert st["simulator"]["joints"] == pytest.approx([-0.79, 1.40, 0.55, 0.97], abs=1e-9)
            row = c.reach(TARGET, timeout=30)
            assert row["status"] == "converged", row
            assert row["error_m"] < 1e-3
            # The robot stops publishing (stopped, not killed): the adapter stops commanding
            # and says so; when its states come again, it goes on.
            # Only what the adapter logs from here on counts.
            before = len(skillfield_log(ns, "ros2"))
            os.kill(robot.p.pid, signal.SIGSTOP)
            try:
                wait_for("the stale states' log line",
                         lambda: "its joint states stopped (none for 100 ms)" in skillfield_log(ns, "ros2")[before:], 10)
                halted = len(skillfield_log(ns, "ros2"))
            finally:
                os.kill(robot.p.pid, signal.SIGCONT)
            wait_for("commanding again", lambda: "good again" in skillfield_log(ns, "ros2")[halted:], 10)
            row = c.reach((-0.25, 0.30, 0.20), timeout=30)
            assert row["status"] == "converged", row
    assert robot.p.poll() is None, robot.text()
    robot.stop()
    assert json.loads(robot.text().strip().splitlines()[-1])["commands"] > 0
    wait_for("the system's processes end", lambda: not processes_of(ns), 10)
    for f in namespace_files(ns):
        os.remove(f)


def test_a_body_that_names_other_joints_gets_no_command(tmp_path, procs):
    """A robot whose joint states name other joints, or carry NaN: the adapter says so and
    never commands it; in a dry run with the right names, it logs the commands and sends
    none."""
    import skillfield
    from conftest import namespace_files, processes_of, unique_namespace

    port, domain = free_port(), BODY_DOMAIN
    ns = unique_namespace("ros2wrong")
    robot = procs(robot_command(port, domain, "--names", "j1,j2,j3,j4"), tmp_path / "robot.log")
    log = tmp_path / "launch.log"
    with skillfield.launch(body_system(tmp_path, port, domain), namespace=ns, timeout=900, log=log) as system:
        ros2_log = wait_for("the adapter's log says so", lambda: (lambda t: t if "without the learned joint" in t else None)(
            (skillfield_log(ns, "ros2"))), 30)
        assert "not commanding the robot" in ros2_log and 'topic="/joint_states"' in ros2_log
        with system.client() as c:
            c.set_task("hand", TARGET)
            time.sleep(2)
            assert c.status().get("simulator") is None
    robot.stop()
    assert json.loads(robot.text().strip().splitlines()[-1])["commands"] == 0
    wait_for("the system's processes end", lambda: not processes_of(ns), 10)
    for f in namespace_files(ns):
        os.remove(f)

    # A broken encoder: after 500 good states, NaN for the first joint. The adapter drops
    # them naming the joint, and sends no command from then on.
    port = free_port()
    ns = unique_namespace("ros2nan")
    robot = procs(robot_command(port, domain, "--nan-after", 500), tmp_path / "robot_nan.log")
    (tmp_path / "nan").mkdir()
    with skillfield.launch(body_system(tmp_path / "nan", port, domain), namespace=ns, timeout=900,
                           log=tmp_path / "launch_nan.log") as system:
        text = wait_for("the NaN's log line", lambda: (lambda t: t if "is NaN" in t else None)(skillfield_log(ns, "ros2")), 30)
        assert "position of `shoulder_pitch` is NaN" in text and 'topic="/joint_states"' in text, text
        assert "not commanding the robot" in text
        # A target while the encoder gives NaN: the robot gets no command.
        with system.client() as c:
            c.set_task("hand", TARGET)
            time.sleep(1.5)
    robot.stop()
    counts = json.loads(robot.text().strip().splitlines()[-1])
    assert counts["commands_after_nan"] == 0, counts
    wait_for("the system's processes end", lambda: not processes_of(ns), 10)
    for f in namespace_files(ns):
        os.remove(f)

    # A dry run: the right names, commands logged, none sent.
    port = free_port()
    ns = unique_namespace("ros2dry")
    robot = procs(robot_command(port, domain), tmp_path / "robot2.log")
    (tmp_path / "dry").mkdir()
    with skillfield.launch(body_system(tmp_path / "dry", port, domain, "dry_run = true\n"), namespace=ns, timeout=900,
                           log=tmp_path / "launch2.log") as system:
        with system.client() as c:
            wait_for("a state from the robot", lambda: c.status().get("simulator"), 30)
            c.set_task("hand", TARGET)
            wait_for("a dry-run log line", lambda: "dry run: not sent" in skillfield_log(ns, "ros2"), 20)
    robot.stop()
    assert json.loads(robot.text().strip().splitlines()[-1])["commands"] == 0
    wait_for("the system's processes end", lambda: not processes_of(ns), 10)
    for f in namespace_files(ns):
        os.remove(f)


def skillfield_log(ns: str, name: str) -> str:
    """The log the launcher keeps of process `name` in namespace `ns` (as
    skillfield_launch::log_path names it)."""
    path = os.path.join(os.environ["SKILLFIELD_CACHE"], "logs", f"{ns}-{name}.log")
    try:
        with open(path, errors="replace") as f:
            return f.read()
    except FileNotFoundError:
        return ""
