"""Sets hand targets one after another and plots the hand's distance to each over time.

    python hand_error_plot.py --out hand_error.png [--namespace NS] [--targets targets.csv]

Needs a running system (`skillfield launch config/systems/icub_reach.toml`). Targets are
`x,y,z` rows of a CSV (as `skillfield babble --targets` writes), default one iCub point.
"""

import argparse
import time

import matplotlib

matplotlib.use("Agg")  # files only: no display needed
import matplotlib.pyplot as plt
import numpy as np
import skillfield

DEFAULT_TARGETS = [(-0.2884, 0.2777, 0.1888)]  # fk of the posture 0,0,0,1.5795


def follow(client, target, seconds):
    """Sets the hand task and samples the hand's distance to the target for `seconds`."""
    client.set_task("hand", target)
    t0, times, errors = time.monotonic(), [], []
    while time.monotonic() - t0 < seconds:
        hand = np.array(client.status()["simulator"]["hand"])
        times.append(time.monotonic() - t0)
        errors.append(np.linalg.norm(hand - target))
        time.sleep(0.02)
    return np.array(times), np.array(errors)


def main():
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--namespace", default=skillfield.DEFAULT_NAMESPACE)
    p.add_argument("--targets", help="CSV with x,y,z columns")
    p.add_argument("--seconds", type=float, default=4.0, help="how long to follow each target")
    p.add_argument("--out", default="hand_error.png")
    a = p.parse_args()
    targets = DEFAULT_TARGETS
    if a.targets:
        targets = np.atleast_2d(np.loadtxt(a.targets, delimiter=",", skiprows=1))[:, :3]
    with skillfield.Client(a.namespace) as client:
        fig, ax = plt.subplots(figsize=(7, 4))
        for k, t in enumerate(targets):
            t = np.asarray(t, dtype=float)
            times, errors = follow(client, t, a.seconds)
            ax.semilogy(times, np.maximum(errors, 1e-6) * 1e3, label=f"target {k + 1}")
            print(f"target {k + 1} {np.round(t, 4).tolist()}: hand error {errors[-1] * 1e3:.3f} mm after {a.seconds} s")
        client.clear_task("hand")
    ax.axhline(1.0, color="grey", linestyle=":", label="1 mm")
    ax.set_xlabel("time since the target was set (s)")
    ax.set_ylabel("hand error (mm)")
    ax.set_title(f"hand error, namespace {a.namespace}")
    ax.legend()
    fig.tight_layout()
    fig.savefig(a.out, dpi=100)
    print(f"wrote {a.out}")


if __name__ == "__main__":
    main()
