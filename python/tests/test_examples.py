"""The examples of python/examples run against a launched system (the posture skill's run is
in test_skill.py)."""

from conftest import EXAMPLES, ROBOT, python_script, sf


def test_the_hand_error_plot_sets_targets_and_draws_the_error(icub, procs, tmp_path):
    targets = tmp_path / "targets.csv"
    sf("babble", "--robot", ROBOT, "--random", 2, "--seed", 3, "--targets", "--out", targets)
    out = tmp_path / "hand_error.png"
    p = procs(
        python_script(EXAMPLES / "hand_error_plot.py", "--namespace", icub.namespace, "--targets", targets,
                      "--seconds", 3, "--out", out),
        tmp_path / "plot.log",
    )
    assert p.wait(120) == 0, p.text()
    text = p.text()
    assert text.count("hand error") == 2, text
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    # Each target was reached within 1 mm in its 3 s.
    for line in text.splitlines():
        if line.startswith("target "):
            mm = float(line.split("hand error ")[1].split(" mm")[0])
            assert mm < 1.0, line
