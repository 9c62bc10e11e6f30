"""`skillfield.train` and `Network`: the same skill as `skillfield train` on the same data."""

import csv

import numpy as np
import pytest

import skillfield
from conftest import KINEMATICS_SPEC, REPO, ROBOT, TARGET, sf

LIMITS_SPEC = REPO / "config" / "skills" / "icub_joint_limits.toml"


@pytest.fixture(scope="module")
def grid(tmp_path_factory):
    """A small babbling grid of the iCub (6 per joint) as CSV, and as an array with its
    columns."""
    d = tmp_path_factory.mktemp("grid")
    path = d / "grid.csv"
    sf("babble", "--robot", ROBOT, "--grid", 6, "--out", path)
    with open(path) as f:
        columns = next(csv.reader(f))
    values = np.loadtxt(path, delimiter=",", skiprows=1)
    return path, columns, values


def same_network(a, b):
    assert [f["name"] for f in a.fields] == [f["name"] for f in b.fields]
    assert [f["hash"] for f in a.fields] == [f["hash"] for f in b.fields]
    assert a.fields == b.fields
    assert a.samples == b.samples and a.nnz == b.nnz and a.data_hash == b.data_hash
    (sa, pa, ia, va), (sb, pb, ib, vb) = a.weights(), b.weights()
    assert sa == sb
    assert np.array_equal(pa, pb) and np.array_equal(ia, ib)
    assert np.array_equal(va.view(np.uint32), vb.view(np.uint32))  # bit for bit


@pytest.mark.parametrize("spec", [KINEMATICS_SPEC, LIMITS_SPEC], ids=["kinematics", "limits"])
def test_train_from_numpy_gives_what_the_cli_trains(grid, tmp_path, spec):
    path, columns, values = grid
    cli_file = tmp_path / "cli.skill"
    sf("train", "--skill", spec, "--data", path, "--out", cli_file)
    cli = skillfield.Network.load(cli_file)
    net = skillfield.train(spec, values, columns=columns)
    same_network(net, cli)
    assert net.data_source.startswith("numpy array")
    # From the CSV path, and from a structured array.
    same_network(skillfield.train(spec, path), cli)
    rec = np.rec.fromarrays(values.T, names=columns)
    same_network(skillfield.train(spec, rec), cli)
    # Saved, the CLI and the services read it.
    out = tmp_path / "py.skill"
    assert net.save(out) == out.stat().st_size
    shown = sf("inspect", out).stdout
    for f in cli.fields:
        assert f"hash {f['hash']:016x}" in shown
    same_network(skillfield.Network.load(out), cli)


def test_query_gives_the_cli_s_solution_manifold(grid, tmp_path):
    path, columns, values = grid
    net = skillfield.train(KINEMATICS_SPEC, values, columns=columns)
    act = net.query({"hand": TARGET}, "joints")
    assert act.shape == (10, 10, 10, 10) and act.dtype == np.float32
    assert act.max() > 0
    shown = sf("query", _saved(net, tmp_path), "--given",
               "hand=" + ",".join(map(str, TARGET)), "--want", "joints").stdout
    assert f"{int((act > 0).sum())} of 10000 units active, maximum {act.max():.3f}" in shown
    fwd = net.query({"joints": [0.0, 0.5, 0.5, 1.0]}, "hand")
    assert fwd.ndim == 3 and fwd.max() > 0


def _saved(net, tmp_path):
    p = tmp_path / "q.skill"
    net.save(p)
    return p


def test_bad_training_input_raises_naming_the_problem_and_writes_nothing(grid, tmp_path):
    path, columns, values = grid
    bad = values.copy()
    bad[3, 5] = np.nan
    with pytest.raises(skillfield.InvalidInputError, match=rf"row 3, column `{columns[5]}`: NaN is not a finite number"):
        skillfield.train(KINEMATICS_SPEC, bad, columns=columns)
    with pytest.raises(skillfield.InvalidInputError, match="shoulder_pitch"):
        skillfield.train(KINEMATICS_SPEC, values[:, 1:], columns=columns[1:])
    with pytest.raises(skillfield.InvalidInputError, match=r"8 columns of values for 7 column names"):
        skillfield.train(KINEMATICS_SPEC, values, columns=columns[:-1])
    with pytest.raises(skillfield.InvalidInputError, match="columns="):
        skillfield.train(KINEMATICS_SPEC, values)
    with pytest.raises(skillfield.InvalidInputError, match="2-D"):
        skillfield.train(KINEMATICS_SPEC, values[0], columns=columns)
    with pytest.raises(skillfield.InvalidInputError, match="appears twice"):
        skillfield.train(KINEMATICS_SPEC, values, columns=[columns[0]] * len(columns))
    with pytest.raises(skillfield.InvalidInputError, match="nothing.toml"):
        skillfield.train(tmp_path / "nothing.toml", values, columns=columns)
    with pytest.raises(skillfield.InvalidInputError, match="missing.csv"):
        skillfield.train(KINEMATICS_SPEC, tmp_path / "missing.csv")
    with pytest.raises(skillfield.InvalidInputError, match="not.skill"):
        (tmp_path / "not.skill").write_bytes(b"not a skill file")
        skillfield.Network.load(tmp_path / "not.skill")
    net = skillfield.train(LIMITS_SPEC, values, columns=columns)
    with pytest.raises(skillfield.InvalidInputError, match="no field `hand`|hand"):
        net.query({"hand": TARGET}, "joints")
    with pytest.raises(skillfield.InvalidInputError, match="also given"):
        net.query({"joints": [0, 1, 0, 1]}, "joints")
    with pytest.raises(skillfield.SkillfieldError):
        net.save(tmp_path / "no" / "such" / "dir" / "x.skill")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["not.skill"]
