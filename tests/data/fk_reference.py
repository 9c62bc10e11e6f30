#!/usr/bin/env python3
"""Reference forward kinematics computed by Pinocchio, for the Rust tests to read.

Run from the repository root (README.md in this folder says how to make the environment):

    .venv/bin/python tests/data/fk_reference.py

It writes three CSVs beside itself, fk_ur5e.csv, fk_panda.csv and fk_icub.csv, each with the
header `<varying joints in chain order>,x,y,z`: the joint values in radians and the tip frame's
position in the root link's frame in metres. Every float is written with repr(), which
round-trips exactly. The first rows are special postures (see SPECIAL below), the rest uniformly
random postures drawn with numpy's default_rng from a fixed seed per arm. Joints of the model
that do not vary stay at pinocchio.neutral(model) (0 for revolute joints).
"""

import math
import os
import sys
import tempfile
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pinocchio as pin

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent.parent  # the repository root (this file is tests/data/fk_reference.py)
URDF_DIR = ROOT / "config" / "robots" / "urdf"

RANDOM_ROWS = 1000

# name, URDF, root link, tip frame, varying joints (chain order), sampling box, seed, CSV.
# The sampling box is "limits" (each joint's URDF <limit lower upper>) or a (lower, upper) pair
# used for every joint.
ARMS = [
    {
        "name": "ur5e",
        "urdf": "ur5e.urdf",
        "root": "base_link",
        "tip": "tool0",
        "joints": [
            "shoulder_pan_joint",
            "shoulder_lift_joint",
            "elbow_joint",
            "wrist_1_joint",
            "wrist_2_joint",
            "wrist_3_joint",
        ],
        "box": (-math.pi, math.pi),
        "seed": 20250101,
        "csv": "fk_ur5e.csv",
    },
    {
        "name": "panda",
        "urdf": "panda.urdf",
        "root": "panda_link0",
        "tip": "panda_link8",
        "joints": [f"panda_joint{i}" for i in range(1, 8)],
        "box": "limits",
        "seed": 20250102,
        "csv": "fk_panda.csv",
    },
    {
        "name": "icub",
        "urdf": "iCubGenova03.urdf",
        "root": "root_link",
        "tip": "r_hand_dh_frame",
        "joints": ["r_shoulder_pitch", "r_shoulder_roll", "r_shoulder_yaw", "r_elbow"],
        "box": "limits",
        "seed": 20250103,
        "csv": "fk_icub.csv",
    },
]


def urdf_limits(urdf_path, joints):
    """(lower, upper) arrays of the named joints' <limit> in the URDF file."""
    by_name = {j.get("name"): j for j in ET.parse(urdf_path).getroot().iter("joint")}
    lower, upper = [], []
    for name in joints:
        joint = by_name[name]
        if joint.get("type") != "revolute":
            sys.exit(f"{urdf_path}: joint {name} is {joint.get('type')}, not revolute")
        limit = joint.find("limit")
        lower.append(float(limit.get("lower")))
        upper.append(float(limit.get("upper")))
    return np.array(lower), np.array(upper)


def find_frame(model, name):
    """Id of the body frame (a link) or, failing that, any frame of that name."""
    if model.existFrame(name, pin.FrameType.BODY):
        return model.getFrameId(name, pin.FrameType.BODY)
    if model.existFrame(name):
        return model.getFrameId(name)
    sys.exit(f"{model.name}: no frame {name}")


def chain_joint_ids(model, frame_id):
    """Ids of the moving joints from the universe to the frame's parent joint, in chain order."""
    parent = model.frames[frame_id].parentJoint
    return [i for i in model.supports[parent] if i != 0]


def special_rows(lower, upper):
    """The postures written first: all zeros, all lower bounds, all upper bounds and the middle
    of the box (left out where it is the zero posture again)."""
    rows = [np.zeros_like(lower), lower.copy(), upper.copy()]
    middle = 0.5 * (lower + upper)
    if np.any(middle != 0.0):
        rows.append(middle)
    return rows


def compute(arm):
    urdf_path = URDF_DIR / arm["urdf"]
    model = pin.buildModelFromUrdf(str(urdf_path))  # no root joint: a fixed base
    data = model.createData()
    root = find_frame(model, arm["root"])
    tip = find_frame(model, arm["tip"])

    # Where each varying joint's value goes in q; each must be a single-angle joint.
    idx_q = []
    for name in arm["joints"]:
        if not model.existJointName(name):
            sys.exit(f"{arm['urdf']}: pinocchio has no joint {name}")
        jid = model.getJointId(name)
        joint = model.joints[jid]
        if joint.nq != 1 or joint.nv != 1:
            sys.exit(f"{arm['urdf']}: joint {name} has nq={joint.nq}, nv={joint.nv}")
        idx_q.append(joint.idx_q)
    # The varying joints must lie, in the order given, on the chain from root to tip; the
    # chain's other moving joints (the iCub's torso and wrist) are held at neutral.
    ids = [model.getJointId(n) for n in arm["joints"]]
    root_chain = chain_joint_ids(model, root)
    if any(i in root_chain for i in ids):
        sys.exit(f"{arm['urdf']}: a varying joint moves the root frame {arm['root']}")
    tip_chain = [i for i in chain_joint_ids(model, tip) if i not in root_chain]
    if [i for i in tip_chain if i in ids] != ids:
        names = [model.names[i] for i in tip_chain]
        sys.exit(f"{arm['urdf']}: the moving joints from {arm['root']} to {arm['tip']} are {names}")
    held = [model.names[i] for i in tip_chain if i not in ids]

    lower, upper = urdf_limits(urdf_path, arm["joints"])
    for k, name in enumerate(arm["joints"]):
        i = idx_q[k]
        if (model.lowerPositionLimit[i], model.upperPositionLimit[i]) != (lower[k], upper[k]):
            sys.exit(f"{arm['urdf']}: pinocchio's limits of {name} differ from the URDF's")
    if arm["box"] != "limits":
        lo, hi = arm["box"]
        lower, upper = np.full(len(ids), lo), np.full(len(ids), hi)

    rng = np.random.default_rng(arm["seed"])
    random = rng.uniform(lower, upper, size=(RANDOM_ROWS, len(ids)))
    postures = special_rows(lower, upper) + list(random)

    q = pin.neutral(model)
    rows = []
    for posture in postures:
        for i, value in zip(idx_q, posture):
            q[i] = value
        pin.forwardKinematics(model, data, q)
        pin.updateFramePlacements(model, data)
        position = (data.oMf[root].inverse() * data.oMf[tip]).translation
        rows.append([float(v) for v in posture] + [float(v) for v in position])
    return rows, held


def write_atomically(path, header, rows):
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(fd, 0o666 & ~umask)  # mkstemp makes the file private; make it an ordinary file
        with os.fdopen(fd, "w", newline="\n") as f:
            f.write(",".join(header) + "\n")
            for row in rows:
                f.write(",".join(repr(v) for v in row) + "\n")
        os.replace(tmp, path)
    except BaseException:
        os.unlink(tmp)
        raise


def main():
    print(f"pinocchio {pin.__version__}, numpy {np.__version__}, Python {sys.version.split()[0]}")
    for arm in ARMS:
        rows, held = compute(arm)
        out = HERE / arm["csv"]
        write_atomically(out, arm["joints"] + ["x", "y", "z"], rows)
        x, y, z = rows[0][-3:]
        print(
            f"{arm['name']}: {len(rows)} rows -> {out.relative_to(ROOT)} "
            f"({arm['tip']} at zero posture: {x:.6f} {y:.6f} {z:.6f})"
        )
        if held:
            print(f"  held at 0 on the chain: {', '.join(held)}")


if __name__ == "__main__":
    main()
