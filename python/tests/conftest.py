"""Fixtures of the Python package's tests: the `skillfield` binary, a skill cache, unique
namespaces, a launched iCub system, and processes that are always stopped and reaped.

Every test that starts processes uses a namespace of its own (`py<pid>_<tag><n>`), gives
each process a hard deadline, and leaves no process and no shared-memory file behind.
"""

import itertools
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
EXAMPLES = REPO / "python" / "examples"
ICUB_REACH = REPO / "config" / "systems" / "icub_reach.toml"
ROBOT = REPO / "config" / "robots" / "icub_right_arm.toml"
KINEMATICS_SPEC = REPO / "config" / "skills" / "icub_kinematics.toml"

# A point the iCub's hand reaches (the README's inverse query: fk of 0,0,0,1.5795).
TARGET = (-0.2884, 0.2777, 0.1888)

_counter = itertools.count()


def _find_binary() -> str:
    env = os.environ.get("SKILLFIELD_BIN")
    if env:
        return env
    built = REPO / "target" / "release" / "skillfield"
    if built.is_file():
        return str(built)
    on_path = shutil.which("skillfield")
    if on_path:
        return on_path
    pytest.exit("no skillfield binary: build it (cargo build --release -p skillfield-cli) or set SKILLFIELD_BIN", 2)


# The package finds the binary through $SKILLFIELD_BIN (as the launcher does); the skills the
# systems train on first use go to one cache for the whole run (kept between runs).
os.environ["SKILLFIELD_BIN"] = _find_binary()
os.environ.setdefault("SKILLFIELD_CACHE", str(REPO / "target" / "pytest-skill-cache"))


def unique_namespace(tag: str) -> str:
    """A namespace no other test or run uses."""
    return f"py{os.getpid()}_{tag}{next(_counter)}"


def namespace_files(ns: str) -> list:
    """The files of namespace `ns` in /dev/shm and /tmp/iceoryx2."""
    prefix = f"sf_{ns}_"
    out = []
    for d in ["/dev/shm", "/tmp/iceoryx2", "/tmp/iceoryx2/services", "/tmp/iceoryx2/nodes"]:
        try:
            out += [f"{d}/{n}" for n in os.listdir(d) if n.startswith(prefix)]
        except FileNotFoundError:
            pass
    return out


def processes_of(ns: str) -> list:
    """Pids of the processes whose command line names namespace `ns`."""
    pids = []
    for p in os.listdir("/proc"):
        if not p.isdigit() or int(p) == os.getpid():
            continue
        try:
            with open(f"/proc/{p}/cmdline", "rb") as f:
                args = f.read().split(b"\0")
        except OSError:
            continue
        if ns.encode() in args:
            pids.append(int(p))
    return pids


def sf(*args, deadline=120.0, check=True):
    """Runs `skillfield ARGS` to completion within `deadline` s; the CompletedProcess."""
    r = subprocess.run(
        [os.environ["SKILLFIELD_BIN"], *map(str, args)],
        capture_output=True,
        text=True,
        timeout=deadline,
        stdin=subprocess.DEVNULL,
    )
    if check and r.returncode != 0:
        raise AssertionError(f"skillfield {' '.join(map(str, args))} failed ({r.returncode}):\n{r.stderr}")
    return r


class Proc:
    """A child process in its own session, stopped (SIGTERM, then SIGKILL to its group) and
    reaped by `stop()` or at the end of the test."""

    def __init__(self, args, log: Path, env=None):
        self.log = log
        with open(log, "wb") as out:
            self.p = subprocess.Popen(
                args,
                stdin=subprocess.DEVNULL,
                stdout=out,
                stderr=subprocess.STDOUT,
                start_new_session=True,
                env=env,
            )

    def text(self) -> str:
        return self.log.read_text(errors="replace")

    def wait(self, deadline: float) -> int:
        try:
            return self.p.wait(timeout=deadline)
        except subprocess.TimeoutExpired:
            self.kill()
            raise AssertionError(f"process overran its deadline of {deadline} s and was killed; log:\n{self.text()}")

    def kill(self) -> None:
        try:
            os.killpg(self.p.pid, signal.SIGKILL)
        except ProcessLookupError:
            pass
        self.p.wait()

    def stop(self, grace: float = 10.0) -> int:
        if self.p.poll() is None:
            self.p.send_signal(signal.SIGTERM)
            try:
                self.p.wait(timeout=grace)
            except subprocess.TimeoutExpired:
                pass
        self.kill()
        return self.p.returncode


@pytest.fixture
def procs():
    """Start processes with `procs(args, log)`; all are stopped and reaped after the test."""
    started = []

    def start(args, log, env=None):
        p = Proc(args, log, env)
        started.append(p)
        return p

    yield start
    for p in started:
        p.stop()


def python_script(script: Path, *args) -> list:
    """The command line running `script` with this interpreter."""
    return [sys.executable, str(script), *map(str, args)]


def wait_for(what: str, ok, deadline: float, every: float = 0.05):
    """Polls `ok()` until it returns a true value (returned) or `deadline` s pass (fails)."""
    end = time.monotonic() + deadline
    while True:
        v = ok()
        if v:
            return v
        if time.monotonic() > end:
            raise AssertionError(f"{what}: not within {deadline} s")
        time.sleep(every)


@pytest.fixture(scope="session")
def icub(tmp_path_factory):
    """The iCub reach system (config/systems/icub_reach.toml) launched with
    `skillfield.launch` in a namespace of its own, for the tests that use a running system;
    stopped at the end, leaving no process or file."""
    import skillfield

    ns = unique_namespace("icub")
    log = tmp_path_factory.mktemp("icub") / "launch.log"
    # A first run trains the kinematics skill (babbling a 10^4 grid): minutes on 2 cores.
    with skillfield.launch(ICUB_REACH, namespace=ns, timeout=900, log=log) as system:
        yield system
    assert not system.running()
    wait_for("the system's processes end", lambda: not processes_of(ns), 10)
    files = namespace_files(ns)
    for f in files:
        os.remove(f)
    assert not files, f"the system left files behind: {files}"
