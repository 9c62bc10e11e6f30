"""Harness: a Python skill against a Rust skill in one run, and the client's and the import's
costs. Prints one Markdown table (docs/python.md keeps the numbers).

    SKILLFIELD_BIN=target/release/skillfield python python/bench/skill_latency.py [--seconds 60]

- Launches config/systems/icub_reach.toml (its Rust `reach` skill at 100 Hz over the iCub's
  10^4-unit motor field) in a namespace of its own, starts the example posture skill
  (python/examples/posture_skill.py, 100 Hz, the same field) as a process of its own, sets a
  hand target, and runs for `--seconds`.
- Response latency: the arbiter logs, per skill as it stops, the time from each response's
  `sent_ns` (stamped as the skill publishes) to its receipt in the arbiter's loop
  (`response latency, sent to received`: p50, p99, max).
- CPU: each skill process's user + system time over the run (from /proc), as a share of one
  core.
- `Client.status()` once the client is open (1000 calls), and `import skillfield` in a fresh
  interpreter (10 runs).
"""

import argparse
import os
import re
import signal
import statistics
import subprocess
import sys
import time
from pathlib import Path

import skillfield

REPO = Path(__file__).resolve().parents[2]
SYSTEM = REPO / "config" / "systems" / "icub_reach.toml"
POSTURE = REPO / "python" / "examples" / "posture_skill.py"
TARGET = (-0.2884, 0.2777, 0.1888)


def cpu_seconds(pid):
    with open(f"/proc/{pid}/stat") as f:
        fields = f.read().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def latency_lines(log_text):
    out = {}
    for line in log_text.splitlines():
        if "response latency, sent to received" not in line:
            continue
        kv = dict(re.findall(r"(\w+)=([^\s]+)", line))
        out[kv["skill"]] = {k: float(kv[k]) for k in ("responses", "p50_us", "p99_us", "max_us")}
    return out


def quantile(v, q):
    v = sorted(v)
    return v[round((len(v) - 1) * q)]


def main():
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--seconds", type=float, default=60.0)
    a = p.parse_args()
    cache = Path(os.environ.setdefault("SKILLFIELD_CACHE", str(REPO / ".skillfield" / "cache")))
    ns = f"pybench{os.getpid()}"
    rows = []
    with skillfield.launch(SYSTEM, namespace=ns, timeout=900) as system:
        with system.client() as c:
            skill = subprocess.Popen(
                [sys.executable, str(POSTURE), "--prefer=-0.5,1.0,0.3,1.2", "--priority", "0.3", "--namespace", ns],
                stdin=subprocess.DEVNULL,
                stdout=subprocess.DEVNULL,
                stderr=subprocess.DEVNULL,
                start_new_session=True,
            )
            try:
                end = time.monotonic() + 30
                while "posture" not in [k["name"] for k in c.skills()]:
                    if time.monotonic() > end:
                        raise SystemExit("the posture skill did not join")
                    time.sleep(0.05)
                c.set_task("hand", TARGET)
                reach_pid = next(pr["pid"] for pr in c.status()["launcher"]["processes"] if pr["name"] == "reach")
                pids = {"reach (Rust)": reach_pid, "posture (Python)": skill.pid}
                cpu0 = {k: cpu_seconds(v) for k, v in pids.items()}
                t0 = time.monotonic()
                time.sleep(a.seconds)
                wall = time.monotonic() - t0
                cpu = {k: (cpu_seconds(v) - cpu0[k]) / wall for k, v in pids.items()}
                rates = {k["name"]: k["rate_hz"] for k in c.skills()}
                # The client: status() once open.
                c.status()
                times = []
                for _ in range(1000):
                    t = time.perf_counter()
                    c.status()
                    times.append(time.perf_counter() - t)
            finally:
                skill.send_signal(signal.SIGTERM)
                skill.wait(timeout=10)
    log = cache / "logs" / f"{ns}-arbiter.log"
    lat = latency_lines(log.read_text())
    imports = []
    for _ in range(10):
        r = subprocess.run(
            [sys.executable, "-c", "import time; t = time.perf_counter(); import skillfield; print(time.perf_counter() - t)"],
            capture_output=True, text=True, check=True,
        )
        imports.append(float(r.stdout))
    print(f"| what | measured ({a.seconds:.0f} s run, namespace {ns}) |")
    print("|---|---|")
    for name, key in [("reach (Rust)", "reach"), ("posture (Python)", "posture")]:
        l = lat[key]
        print(
            f"| {name}: response `sent_ns` to receipt at the arbiter | p50 {l['p50_us']:.1f} us, p99 {l['p99_us']:.1f} us, max {l['max_us']:.0f} us ({l['responses']:.0f} responses, {rates.get(key, 0):.1f} Hz) |"
        )
        print(f"| {name}: CPU | {100 * cpu[name]:.1f} % of one core |")
    print(f"| p50 difference, Python - Rust | {lat['posture']['p50_us'] - lat['reach']['p50_us']:+.1f} us |")
    print(
        f"| `Client.status()` once open (1000 calls) | p50 {1e3 * quantile(times, 0.5):.2f} ms, p99 {1e3 * quantile(times, 0.99):.2f} ms |"
    )
    print(f"| `import skillfield` (10 fresh interpreters) | median {1e3 * statistics.median(imports):.0f} ms, max {1e3 * max(imports):.0f} ms |")


if __name__ == "__main__":
    main()
