"""Python skills (`skillfield.Skill`, `skillfield.run_skill`) in a running iCub system."""

import glob
import os
import signal
import time

import numpy as np
import pytest

import skillfield
from conftest import (
    EXAMPLES,
    ICUB_REACH,
    TARGET,
    namespace_files,
    processes_of,
    python_script,
    sf,
    unique_namespace,
    wait_for,
)

JOINTS = ["shoulder_pitch", "shoulder_roll", "shoulder_yaw", "elbow"]


def joints_of(row):
    return np.array([row[j] for j in JOINTS])


def kinematics_network():
    """The iCub kinematics skill the system trained (in the run's skill cache)."""
    for f in glob.glob(os.path.join(os.environ["SKILLFIELD_CACHE"], "**", "*.skill"), recursive=True):
        net = skillfield.Network.load(f)
        if net.name == "icub_kinematics":
            return net
    raise AssertionError("no icub_kinematics skill in the cache")


def grid_distance(motor, a, b):
    """Largest per-joint distance between postures `a` and `b`, in motor grid steps."""
    lo, hi = np.array(motor.ranges).T
    step = (hi - lo) / (np.array(motor.shape) - 1)
    return float(np.max(np.abs((np.asarray(a) - np.asarray(b)) / step)))


def test_a_python_skill_joins_moves_the_final_posture_toward_its_preference_and_stops(icub, procs, tmp_path):
    motor = skillfield.motor_field(system=ICUB_REACH)
    with icub.client() as c:
        alone = c.reach(TARGET, timeout=20)
        assert alone["status"] == "converged", alone
        a = joints_of(alone)
        # A posture the kinematics skill holds for the target, far from where the reach skill
        # alone ends: the preference.
        act = kinematics_network().query({"hand": list(TARGET)}, "joints").ravel()
        centres = motor.centers()[act >= 0.5 * act.max()]
        far = max(centres, key=lambda p: grid_distance(motor, p, a))
        assert grid_distance(motor, far, a) >= 3, "the target's solutions all lie near one posture"
        c.clear_task("hand")
        skill = procs(
            python_script(EXAMPLES / "posture_skill.py", "--prefer=" + ",".join(map(repr, far.tolist())),
                          "--priority", 0.3, "--namespace", icub.namespace),
            tmp_path / "posture.log",
        )

        def joined():
            ks = {k["name"]: k for k in c.skills()}
            return ks.get("posture", {}).get("state") == "active" and ks

        ks = wait_for("the posture skill joins and contributes", joined, 30)
        assert ks["posture"]["priority"] == pytest.approx(0.3)
        assert c.status()["arbiter"]["regime"] == "strict"
        with_pref = c.reach(TARGET, timeout=30)
        b = joints_of(with_pref)
        # The reach still ends within 1 mm, and the posture moved toward the preference.
        assert with_pref["status"] == "converged", with_pref
        assert with_pref["error_m"] < 1e-3
        d_alone, d_with = grid_distance(motor, a, far), grid_distance(motor, b, far)
        print(f"\nposture skill: {d_alone:.2f} -> {d_with:.2f} grid steps from the preferred posture; "
              f"hand error {alone['error_m'] * 1e3:.3f} -> {with_pref['error_m'] * 1e3:.3f} mm")
        assert d_with < d_alone - 1.0, f"final posture {b} vs alone {a}, preferred {far}: {d_with} vs {d_alone} grid steps"
        c.clear_task("hand")
        c.stop_skill("posture")
        assert skill.wait(10) == 0, skill.text()
        assert "skill `posture` stopped after" in skill.text()
        assert "posture" not in c.skill_names()
        wait_for("the arbiter drops the skill", lambda: "posture" not in [k["name"] for k in c.skills()], 10)


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT], ids=["SIGTERM", "SIGINT"])
def test_a_signal_stops_a_python_skill_cleanly_and_leaves_no_file(procs, tmp_path, sig):
    ns = unique_namespace("sig")
    p = procs(
        python_script(EXAMPLES / "posture_skill.py", "--prefer=-0.5,1.0,0.3,1.2", "--namespace", ns,
                      "--system", ICUB_REACH),
        tmp_path / "skill.log",
    )
    c = skillfield.Client(ns)
    wait_for("the skill registers", lambda: "posture" in c.skill_names(), 30)
    c.close()
    time.sleep(0.5)  # it opens its last ports just after it is listed: signal the running skill
    p.p.send_signal(sig)
    assert p.wait(10) == 0, p.text()
    assert "stopped after" in p.text()
    assert processes_of(ns) == []
    assert namespace_files(ns) == []


class Returns(skillfield.Skill):
    """Returns what `make(motor)` makes; for the bad-input tests."""

    def __init__(self, make):
        self.make = make

    def respond(self, state, tasks):
        return self.make(self.motor)


def _raise(_):
    raise ZeroDivisionError("the skill's own error")


@pytest.mark.parametrize(
    "make,error,match",
    [
        (lambda m: np.zeros(m.units - 1, np.float32), skillfield.InvalidInputError,
         r"shape \[9999\]; the motor field `joints` has 10000 units"),
        (lambda m: np.zeros((10, 10, 100)), skillfield.InvalidInputError, r"shape \[10, 10, 100\]"),
        (lambda m: np.full(m.units, np.nan, np.float32), skillfield.InvalidInputError, r"NaN at unit 0"),
        (lambda m: -np.ones(m.shape), skillfield.InvalidInputError, r"-1 at unit 0 .* finite and >= 0"),
        (_raise, ZeroDivisionError, "the skill's own error"),
    ],
    ids=["wrong-size", "wrong-shape", "nan", "negative", "raises"],
)
def test_a_bad_response_stops_the_skill_with_a_clear_exception_and_the_system_runs_on(icub, make, error, match):
    with icub.client() as c:
        before = [k["name"] for k in c.skills()]
        with pytest.raises(error, match=match):
            skillfield.run_skill(Returns(make), namespace=icub.namespace, name="bad", priority=0.1)
        # Its service goes once the arbiter has dropped its reader (as for a Rust skill).
        wait_for("the skill's service goes", lambda: "bad" not in c.skill_names(), 10)
        wait_for("the arbiter drops it", lambda: [k["name"] for k in c.skills()] == before, 10)
        row = c.reach(TARGET, timeout=20)
        assert row["status"] == "converged"
        c.clear_task("hand")


def test_bad_skill_options_are_refused_before_anything_runs(icub):
    class NoTask(skillfield.Skill):
        def respond(self, state, tasks):
            return None

    with pytest.raises(skillfield.InvalidInputError, match="must be finite and >= 0"):
        skillfield.run_skill(NoTask(), namespace=icub.namespace, priority=-1.0)
    with pytest.raises(skillfield.InvalidInputError, match="skill name"):
        skillfield.run_skill(NoTask(), namespace=icub.namespace, name="a/b")
    with pytest.raises(skillfield.InvalidInputError, match=r'task_fields\["hand"\]'):
        t = NoTask()
        t.task_fields = {"hand": [(0.0, 0.0)]}
        skillfield.run_skill(t, namespace=icub.namespace)
    with pytest.raises(skillfield.InvalidInputError, match="rate_hz"):
        skillfield.run_skill(NoTask(), namespace=icub.namespace, rate_hz=0)
    elsewhere = unique_namespace("nolauncher")
    with pytest.raises(skillfield.NotRunningError, match="no launcher runs in namespace"):
        skillfield.run_skill(NoTask(), namespace=elsewhere)
    assert namespace_files(elsewhere) == []
    with pytest.raises(skillfield.InvalidInputError, match="a skillfield.Skill"):
        skillfield.run_skill(object(), namespace=icub.namespace)


def test_a_skill_with_a_task_field_sees_its_target_and_the_cli_checks_against_its_ranges(icub, procs, tmp_path):
    script = tmp_path / "echo_skill.py"
    script.write_text(
        "import sys, numpy as np, skillfield\n"
        "class Echo(skillfield.Skill):\n"
        "    task_fields = {'posture_hint': [(0.0, 1.0)]}\n"
        "    def respond(self, state, tasks):\n"
        "        t = tasks.get('posture_hint')\n"
        "        if t is not None and not getattr(self, 'seen', False):\n"
        "            self.seen = True\n"
        "            print('target', t.values.tolist(), t.relation, flush=True)\n"
        "        return None  # contributes nothing\n"
        f"skillfield.run_skill(Echo(), namespace={icub.namespace!r}, name='echo', priority=0.05)\n"
    )
    p = procs(python_script(script), tmp_path / "echo.log")
    with icub.client() as c:
        wait_for("echo joins", lambda: "echo" in [k["name"] for k in c.skills()], 30)
        with pytest.raises(skillfield.InvalidInputError, match=r"outside the field's range \[0, 1\]"):
            c.set_task("posture_hint", [2.0])
        c.set_task("posture_hint", [0.25], relation=">=")
        wait_for("the skill sees its target", lambda: "target [0.25] >=" in p.text(), 10)
        st = {k["name"]: k for k in c.skills()}["echo"]["state"]
        assert st == "idle", st  # it returned None: no contribution
        c.clear_task("posture_hint")
        # Stopped from the CLI, as a Rust skill.
        assert "skill `echo` stopped" in sf("skill", "stop", "echo", "--namespace", icub.namespace).stdout
    assert p.wait(10) == 0, p.text()


@pytest.mark.parametrize("with_model", [True, False], ids=["local-model", "no-model"])
def test_a_local_model_from_python_refines_the_command_to_its_target(icub, procs, tmp_path, with_model):
    """A skill alone on a 1-D task (the elbow at a value between two unit centres) whose
    response is the slab of postures at the unit below it: the field selects there, half a
    grid step (0.1 rad) off. With its local model (d elbow / d joints, the error) the
    refinement takes the elbow the rest of the way; without one the arm stays off."""
    motor = skillfield.motor_field(system=ICUB_REACH)
    lo, hi = motor.ranges[3]
    step = (hi - lo) / (motor.shape[3] - 1)
    goal = lo + 4.5 * step  # midway between units 4 and 5
    model = (
        "    def local_model(self, state):\n"
        "        return [[0.0, 0.0, 0.0, 1.0]], [self.goal - state.joints[3]]\n"
    ) if with_model else ""
    script = tmp_path / "elbow_skill.py"
    script.write_text(
        "import numpy as np, skillfield\n"
        "class Elbow(skillfield.Skill):\n"
        f"    task_fields = {{'elbow_goal': [({lo!r}, {hi!r})]}}\n"
        "    def respond(self, state, tasks):\n"
        "        t = tasks.get('elbow_goal')\n"
        "        if t is None:\n"
        "            return None\n"
        "        self.goal = t.values[0]\n"
        "        lo, hi = self.motor.ranges[3]\n"
        "        k = int(np.floor((self.goal - lo) / (hi - lo) * (self.motor.shape[3] - 1)))\n"
        "        r = np.zeros(self.motor.shape, np.float32)\n"
        "        r[..., k] = 1.0\n"
        "        return r\n"
        + model
        + f"skillfield.run_skill(Elbow(), namespace={icub.namespace!r}, name='elbow', priority=1.0)\n"
    )
    p = procs(python_script(script), tmp_path / "elbow.log")
    with icub.client() as c:
        assert c.task_fields() == [], "another test left a task set"
        wait_for("elbow joins", lambda: "elbow" in [k["name"] for k in c.skills()], 30)
        c.set_task("elbow_goal", [goal])

        def settled():
            st = c.status()
            sim = st["simulator"]
            if not (st["arbiter"]["solution"] and sim and not sim["moving"]):
                return None
            if with_model and abs(sim["joints"][3] - goal) >= 1e-3:
                return None
            return st

        time.sleep(1.0)  # the selection forms and the arm starts moving
        try:
            st = wait_for("the arm settles", settled, 30)
        except AssertionError:
            raise AssertionError(f"the arm did not settle at the goal {goal}: {c.status()}") from None
        elbow = {k["name"]: k for k in st["skills"]}["elbow"]
        assert elbow["state"] == "active"
        off = abs(st["simulator"]["joints"][3] - goal)
        if with_model:
            assert off < 1e-3 and elbow["task_error"] < 1e-3, (off, elbow)
        else:
            assert off > 0.25 * step, f"without a local model the elbow ended {off} rad from the goal"
        c.clear_task("elbow_goal")
        c.stop_skill("elbow")
    assert p.wait(10) == 0, p.text()
