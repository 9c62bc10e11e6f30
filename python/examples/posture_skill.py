"""A posture skill in Python: the arm prefers one posture, among those the other skills allow.

    python posture_skill.py --prefer=-0.5,1.0,0.3,1.2 --priority 0.3 [--namespace NS]

Run it beside a launched system (`skillfield launch config/systems/icub_reach.toml`); stop it
with Ctrl-C or `skillfield skill stop posture`.
"""

import argparse

import numpy as np
import skillfield


class Posture(skillfield.Skill):
    def __init__(self, prefer, width):
        self.prefer, self.width = np.asarray(prefer, dtype=float), width

    def start(self):  # self.motor is set: compute the response once
        lo, hi = np.array(self.motor.ranges).T
        steps = (self.motor.centers() - self.prefer) * (np.array(self.motor.shape) - 1) / (hi - lo)
        bump = np.exp(-0.5 * (steps**2).sum(axis=1) / self.width**2)
        # Eq. 19's plateau passes responses between 0.2 and 0.3 graded: a slope toward `prefer`.
        self.response = (0.2 + 0.1 * bump).astype(np.float32)

    def respond(self, state, tasks):
        return self.response  # no task field: it contributes whenever it returns an array


if __name__ == "__main__":
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--prefer", required=True, help="the preferred posture, one angle per joint (rad)")
    p.add_argument("--width", type=float, default=3.0, help="how far the preference reaches (grid steps)")
    p.add_argument("--priority", type=float, default=0.3)
    p.add_argument("--namespace", default=skillfield.DEFAULT_NAMESPACE)
    p.add_argument("--name", default="posture")
    p.add_argument("--system", help="system file (default: the one the namespace's launcher runs)")
    a = p.parse_args()
    skill = Posture([float(v) for v in a.prefer.split(",")], a.width)
    n = skillfield.run_skill(skill, namespace=a.namespace, name=a.name, priority=a.priority, system=a.system)
    print(f"skill `{a.name}` stopped after {n} responses")
