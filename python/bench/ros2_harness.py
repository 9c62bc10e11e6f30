"""The ROS 2 adapter's numbers (docs/ros2.md), measured with zenoh-ros2-sdk 0.1.8 on loopback.

1. `/joint_states` as the SDK receives it over `--seconds` (default 60): the rate, and gaps
   in the attachment's sequence numbers; the adapter's CPU over the same window (its
   utime + stime from /proc, as a share of one core), with the simulator at 1 kHz.
2. The latency the adapter adds: an SDK `PointStamped` target's publication (the source
   timestamp of its attachment) to the task table's acknowledgement (the adapter's log line
   `task acknowledged ... latency_ms`), `--targets` of them; p50 and p99. Twice: with the
   SDK's 1 kHz `/joint_states` subscriber of step 1 still running, and after it closed.
3. Body mode: the SDK robot (python/examples/ros2_robot.py) at 500 Hz as the body, `reach`
   on `--reach` random reachable targets (`babble --random --targets --seed 1`), beside the
   built-in simulator on the same targets in the same run: median error and time per target.

Run from the repository's root after a release build, in the pinned venv:

    target/py-venv/bin/python python/bench/ros2_harness.py --out target/ros2-harness

`--realtime 50` adds the system file's `[realtime] priority = 50` (the simulator and the
arbiter under SCHED_FIFO; it needs root or CAP_SYS_NICE).
"""

import argparse
import csv
import json
import os
import re
import signal
import socket
import statistics
import subprocess
import sys
import threading
import time
from pathlib import Path

from rosbags.typesys import Stores, get_typestore
import zenoh_ros2_sdk as sdk
from zenoh_ros2_sdk.session import ZenohSession

REPO = Path(__file__).resolve().parents[2]
BIN = os.environ.get("SKILLFIELD_BIN", str(REPO / "target" / "release" / "skillfield"))
JAZZY = get_typestore(Stores.ROS2_JAZZY)
JOINTS = ["shoulder_pitch", "shoulder_roll", "shoulder_yaw", "elbow"]
CHILDREN = []
REALTIME = None  # --realtime


def free_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def start(args, log, env=None):
    out = open(log, "wb")
    p = subprocess.Popen([str(a) for a in args], stdout=out, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL,
                         start_new_session=True, env=env)
    CHILDREN.append(p)
    return p


def stop(p, grace=10):
    if p.poll() is None:
        p.send_signal(signal.SIGTERM)
        try:
            p.wait(grace)
        except subprocess.TimeoutExpired:
            pass
    try:
        os.killpg(p.pid, signal.SIGKILL)
    except ProcessLookupError:
        pass
    p.wait()


def wait_for(what, ok, deadline):
    end = time.monotonic() + deadline
    while True:
        v = ok()
        if v:
            return v
        if time.monotonic() > end:
            raise SystemExit(f"{what}: not within {deadline} s")
        time.sleep(0.05)


def sf(*args):
    return subprocess.run([BIN, *map(str, args)], capture_output=True, text=True, timeout=900, check=True)


def system_file(out: Path, name: str, ros2: str) -> Path:
    text = (REPO / "config" / "systems" / "icub_reach.toml").read_text()
    text = text.replace('"../robots/', f'"{REPO}/config/robots/').replace('"../skills/', f'"{REPO}/config/skills/')
    f = out / f"{name}.toml"
    if REALTIME:
        # The system file's own option: simulator and arbiter under SCHED_FIFO (needs root
        # or CAP_SYS_NICE; refused with a warning, and normal scheduling, otherwise).
        text += f"\n[realtime]\npriority = {REALTIME}\n"
    f.write_text(text + ros2)
    return f


def launched(system, ns, log):
    p = start([BIN, "launch", system, "--namespace", ns], log)
    wait_for(f"{ns} up", lambda: "running in namespace" in Path(log).read_text(errors="replace") or p.poll() is not None,
             900)
    if p.poll() is not None:
        raise SystemExit(Path(log).read_text())
    return p


def cpu_seconds(pid):
    with open(f"/proc/{pid}/stat") as f:
        fields = f.read().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


class SeqSubscriber(sdk.ROS2Subscriber):
    """The SDK's subscriber, also reading each sample's attachment (its sequence number)."""

    def __init__(self, *a, **kw):
        self.seqs = []
        super().__init__(*a, **kw)

    def _listener(self, sample):
        att = sample.attachment
        if att is not None:
            self.seqs.append(int.from_bytes(att.to_bytes()[:8], "little", signed=True))
        super()._listener(sample)


def session(port):
    ZenohSession._instance = None
    s = ZenohSession.get_instance("127.0.0.1", port)
    s.store = JAZZY
    for t in ("sensor_msgs/msg/JointState", "std_msgs/msg/String", "geometry_msgs/msg/PointStamped"):
        s._registered_types[t] = t
    return s


def kw(t, port, domain):
    return dict(msg_type=t, type_hash=JAZZY.hash_rihs01(t), router_port=port, domain_id=domain)


def latency(pub, src, targets):
    """`targets` PointStamped targets, each after the last one's acknowledgement: the
    adapter's `latency_ms` (and its network and adapter shares) p50, p99 and max."""
    T = JAZZY.types
    pts = [(-0.2884, 0.2777, 0.1888), (-0.25, 0.30, 0.20)]
    count = lambda: len(re.findall(r"latency_ms=", src.read_text(errors="replace")))
    before = count()
    for k in range(targets):
        x, y, z = pts[k % 2]
        now = time.time_ns()
        pub.publish(header=T["std_msgs/msg/Header"](stamp=T["builtin_interfaces/msg/Time"](sec=now // 10**9, nanosec=now % 10**9),
                                                    frame_id=""), point=T["geometry_msgs/msg/Point"](x=x, y=y, z=z))
        wait_for("the acknowledgement", lambda: count() > before + k, 15)
        time.sleep(0.05)
    text = src.read_text(errors="replace")
    r = {"targets": 0}
    for key in ("latency", "network", "adapter"):
        v = sorted(float(x) for x in re.findall(key + r"_ms=([0-9.]+)", text)[before:])
        q = lambda p: v[min(len(v) - 1, round(p * (len(v) - 1)))]
        name = "" if key == "latency" else key + "_"
        r["targets"] = len(v)
        r.update({name + "p50": round(q(0.5), 2), name + "p99": round(q(0.99), 2), name + "max": round(v[-1], 2)})
    return r


def joint_states_and_latency(out, seconds, targets, report):
    port, domain = free_port(), 61
    ns = f"r2h{os.getpid()}a"
    sysf = system_file(out, "view", f'\n[ros2]\nlisten = ["tcp/127.0.0.1:{port}"]\ndomain_id = {domain}\n')
    launcher = launched(sysf, ns, out / "view-launch.log")
    try:
        ros2_pid = wait_for("the adapter's pid", lambda: next(
            (int(p) for p in os.listdir("/proc") if p.isdigit() and is_adapter(p, ns)), None), 30)
        s = session(port)
        count = [0]
        sub = SeqSubscriber(topic="/joint_states", callback=lambda m: count.__setitem__(0, count[0] + 1),
                            **kw("sensor_msgs/msg/JointState", port, domain))
        wait_for("joint states", lambda: count[0] > 100, 30)
        n0, s0, c0, t0 = count[0], len(sub.seqs), cpu_seconds(ros2_pid), time.monotonic()
        time.sleep(seconds)
        n1, c1, t1 = count[0], cpu_seconds(ros2_pid), time.monotonic()
        seqs = sub.seqs[s0:]
        gaps = sum(1 for a, b in zip(seqs, seqs[1:]) if b != a + 1)
        missing = sum(b - a - 1 for a, b in zip(seqs, seqs[1:]) if b > a + 1)
        report["joint_states"] = {"seconds": round(t1 - t0, 2), "received": n1 - n0,
                                  "rate_hz": round((n1 - n0) / (t1 - t0), 1), "sequence_gaps": gaps,
                                  "missing": missing, "adapter_cpu_percent_of_a_core": round(100 * (c1 - c0) / (t1 - t0), 1)}
        print(json.dumps(report["joint_states"]), flush=True)
        # Latency: targets alternating between two reachable points; once with the SDK's
        # 1 kHz /joint_states subscriber still taking every state (a Python process busy on
        # the same 2 cores), once after it closed.
        pub = sdk.ROS2Publisher(topic="/skillfield/target", **kw("geometry_msgs/msg/PointStamped", port, domain))
        time.sleep(1)
        src = Path(os.environ.get("SKILLFIELD_CACHE", REPO / ".skillfield" / "cache")) / "logs" / f"{ns}-ros2.log"
        report["target_latency_ms"] = latency(pub, src, targets)
        print(json.dumps(report["target_latency_ms"]), flush=True)
        sub.close()
        time.sleep(1)
        report["target_latency_ms_without_joint_states_subscriber"] = latency(pub, src, targets)
        print(json.dumps(report["target_latency_ms_without_joint_states_subscriber"]), flush=True)
        (out / "view-ros2.log").write_text(src.read_text(errors="replace"))
        pub.close()
        s.close()
    finally:
        stop(launcher)


def is_adapter(pid, ns):
    try:
        with open(f"/proc/{pid}/cmdline", "rb") as f:
            a = f.read().split(b"\0")
    except OSError:
        return False
    return b"ros2" in a and ns.encode() in a


def reach_rows(sysf, ns, targets, out_csv):
    sf("reach", "--system", sysf, "--attach", "--namespace", ns, "--targets", targets, "--out", out_csv, "--timeout", 30)
    with open(out_csv) as f:
        return list(csv.DictReader(f))


def summary(rows):
    err = [float(r["error_m"]) * 1e3 for r in rows]
    sec = [float(r["seconds"]) for r in rows]
    return {"targets": len(rows), "converged": sum(r["status"] == "converged" for r in rows),
            "median_error_mm": round(statistics.median(err), 4), "max_error_mm": round(max(err), 4),
            "median_seconds": round(statistics.median(sec), 3), "mean_seconds": round(statistics.mean(sec), 3)}


def body_mode(out, n, report):
    targets = out / "targets.csv"
    sf("babble", "--robot", REPO / "config" / "robots" / "icub_right_arm.toml", "--random", n, "--seed", 1, "--targets",
       "--out", targets)
    # The built-in simulator.
    ns = f"r2h{os.getpid()}s"
    sim = system_file(out, "sim", "")
    launcher = launched(sim, ns, out / "sim-launch.log")
    try:
        report["reach_simulator"] = summary(reach_rows(sim, ns, targets, out / "sim.csv"))
    finally:
        stop(launcher)
    print(json.dumps(report["reach_simulator"]), flush=True)
    # The SDK robot at 500 Hz as the body.
    port, domain = free_port(), 62
    ns = f"r2h{os.getpid()}b"
    body = system_file(out, "body", f'\n[ros2]\nlisten = ["tcp/127.0.0.1:{port}"]\ndomain_id = {domain}\nbody = true\n')
    robot = start([sys.executable, REPO / "python" / "examples" / "ros2_robot.py", "--port", port, "--domain", domain,
                   "--joints", ",".join(JOINTS), "--initial=-0.79,1.40,0.55,0.97", "--rate", 500, "--duration", 3600],
                  out / "robot.log")
    launcher = launched(body, ns, out / "body-launch.log")
    try:
        report["reach_ros2_body"] = summary(reach_rows(body, ns, targets, out / "body.csv"))
    finally:
        stop(launcher)
        stop(robot)
    report["reach_ros2_body"]["robot"] = json.loads(Path(out / "robot.log").read_text().strip().splitlines()[-1])
    print(json.dumps(report["reach_ros2_body"]), flush=True)


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--out", type=Path, default=REPO / "target" / "ros2-harness")
    p.add_argument("--seconds", type=float, default=60)
    p.add_argument("--targets", type=int, default=200)
    p.add_argument("--reach", type=int, default=30)
    p.add_argument("--skip-body", action="store_true")
    p.add_argument("--realtime", type=int, metavar="PRIORITY",
                   help="add [realtime] priority = PRIORITY to the system files")
    a = p.parse_args()
    report = {}
    global REALTIME
    REALTIME = a.realtime
    report["realtime_priority"] = a.realtime
    a.out.mkdir(parents=True, exist_ok=True)
    os.environ.setdefault("SKILLFIELD_CACHE", str(REPO / "target" / "pytest-skill-cache"))
    try:
        joint_states_and_latency(a.out, a.seconds, a.targets, report)
        if not a.skip_body:
            body_mode(a.out, a.reach, report)
    finally:
        for c in CHILDREN:
            stop(c)
    (a.out / "report.json").write_text(json.dumps(report, indent=1))
    print(json.dumps(report, indent=1))


if __name__ == "__main__":
    main()
