"""`skillfield.Client` against a system started with `skillfield.launch`."""

import json
import time

import numpy as np
import pytest

import skillfield
from conftest import REPO as ROOT
from conftest import TARGET, namespace_files, sf, unique_namespace


def test_status_and_skills_are_what_the_cli_prints(icub):
    with icub.client() as c:
        st = c.status()
        cli = json.loads(sf("status", "--json", "--namespace", icub.namespace).stdout)
        assert st.keys() == cli.keys()
        assert st["namespace"] == icub.namespace
        assert st["launcher"]["system"] == "icub_reach"
        assert [k["name"] for k in st["skills"]] == [k["name"] for k in cli["skills"]]
        skills = c.skills()
        listed = json.loads(sf("skill", "list", "--json", "--namespace", icub.namespace).stdout)["skills"]
        assert [k["name"] for k in skills] == [k["name"] for k in listed] == ["reach"]
        assert skills[0].keys() == listed[0].keys()
        assert {"name", "host", "priority", "state"} <= skills[0].keys()
        assert c.system_file().endswith("icub_reach.toml")


def test_set_and_clear_a_task_and_reach_a_target(icub):
    with icub.client() as c:
        c.set_task("hand", TARGET)
        assert "hand" in c.task_fields()
        cli = sf("status", "--json", "--namespace", icub.namespace).stdout
        assert "hand" in c.task_fields() and json.loads(cli)["namespace"] == icub.namespace
        c.clear_task("hand")
        assert "hand" not in c.task_fields()
        row = c.reach(TARGET, timeout=20)
        assert row["status"] == "converged", row
        assert row["error_m"] < 1e-3
        # The columns of reach's CSV.
        for col in ["target_x", "target_y", "target_z", "shoulder_pitch", "elbow", "hand_x", "error_m",
                    "cycles", "reselections", "set_unix_s", "seconds", "arrived_s", "first_command_s",
                    "selected_elbow", "start_elbow", "status"]:
            assert col in row, col
        hand = np.array([row["hand_x"], row["hand_y"], row["hand_z"]])
        assert np.linalg.norm(hand - TARGET) == pytest.approx(row["error_m"], abs=1e-12)
        c.clear_task("hand")


def test_bad_input_raises_a_clear_exception_and_leaves_the_system_as_it_was(icub):
    with icub.client() as c:
        c.set_task("hand", TARGET)
        before = c.task_fields()
        skills = [k["name"] for k in c.skills()]
        with pytest.raises(skillfield.InvalidInputError, match=r"task `hand`: 2 values for a 3-D field"):
            c.set_task("hand", [0.1, 0.2])
        with pytest.raises(skillfield.InvalidInputError, match=r"task `hand`: value 1 \(NaN\) is not finite"):
            c.set_task("hand", [-0.28, float("nan"), 0.18])
        with pytest.raises(skillfield.InvalidInputError, match=r"no running skill has a task field `elbow_pose`"):
            c.set_task("elbow_pose", [1.0])
        with pytest.raises(skillfield.InvalidInputError, match=r"relation `<`"):
            c.set_task("hand", TARGET, relation="<")
        with pytest.raises(skillfield.InvalidInputError, match=r"no task is set on field `quality`"):
            c.clear_task("quality")
        with pytest.raises(skillfield.InvalidInputError, match=r"target: 3 values"):
            c.reach([0.1, 0.2])
        with pytest.raises(skillfield.InvalidInputError, match=r"unknown option 'priorty'"):
            c.start_skill("missing.skill", priorty=2)
        with pytest.raises(skillfield.InvalidInputError, match=r"missing\.skill"):
            c.start_skill("missing.skill")
        with pytest.raises(skillfield.InvalidInputError):
            c.stop_skill("no/such")
        # Untouched: the same tasks, the same skills, still commanding the target.
        assert c.task_fields() == before
        assert [k["name"] for k in c.skills()] == skills
        assert c.status()["arbiter"]["solution"]
        c.clear_task("hand")


def test_a_closed_namespace_raises_not_running():
    ns = unique_namespace("closed")
    c = skillfield.Client(ns)
    t = time.monotonic()
    with pytest.raises(skillfield.NotRunningError, match=f"no arbiter is running in namespace `{ns}`"):
        c.status()
    with pytest.raises(skillfield.NotRunningError):
        c.skills()
    with pytest.raises(skillfield.NotRunningError):
        c.clear_task("hand")
    assert time.monotonic() - t < 30
    c.close()
    with pytest.raises(skillfield.SkillfieldError, match="closed"):
        c.status()
    assert namespace_files(ns) == []


def test_launch_refuses_a_bad_system_file_with_its_error(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text('name = "x"\n')
    ns = unique_namespace("badsys")
    with pytest.raises(skillfield.FailedError, match=r"bad\.toml"):
        skillfield.launch(bad, namespace=ns, timeout=60, log=tmp_path / "launch.log")
    assert namespace_files(ns) == []


def test_a_skill_trained_from_numpy_starts_through_the_launcher_and_stops(icub, tmp_path):
    grid = tmp_path / "grid.csv"
    sf("babble", "--robot", ROOT / "config" / "robots" / "icub_right_arm.toml", "--grid", 10, "--out", grid)
    data = np.genfromtxt(grid, delimiter=",", names=True)
    net = skillfield.train(ROOT / "config" / "skills" / "icub_shoulder_roll.toml", data)
    path = tmp_path / "roll.skill"
    net.save(path)
    with icub.client() as c:
        started = c.start_skill(path, name="roll", priority=2.0, tasks={"shoulder_roll": [1.2]})
        assert started["name"] == "roll"
        assert started["supervisor"] == {"launcher": c.status()["launcher"]["pid"]}
        assert started["state"] == "active"
        with pytest.raises(skillfield.InvalidInputError, match="already running"):
            c.start_skill(path, name="roll")
        listed = {k["name"]: k for k in c.skills()}
        assert listed["roll"]["priority"] == pytest.approx(2.0)
        c.stop_skill("roll")
        assert "roll" not in c.skill_names()
