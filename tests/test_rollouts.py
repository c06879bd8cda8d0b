import subprocess
import sys

import h5py
import numpy as np
import pytest

from dpi.errors import RolloutFileError
from dpi.io.rollouts import RolloutFile, RolloutSet, RolloutWriter, split_paths, write_rollouts
from tests.helpers import ROOT, make_rollout


def write(path, rollouts):
    write_rollouts(path, rollouts, env="boxbath", dt=1 / 60, generator="test", config="a: 1\n")


def run_validate(path):
    return subprocess.run(
        [sys.executable, "-m", "dpi.io.validate", str(path)], cwd=ROOT, capture_output=True, text=True
    )


def test_round_trip_keeps_every_field(tmp_path):
    path = tmp_path / "boxbath" / "train.h5"
    originals = [make_rollout(seed=s) for s in range(3)]
    write(path, originals)
    with RolloutFile(path) as f:
        assert (f.env, len(f), f.dt, f.attrs["generator"], f.attrs["config"]) == (
            "boxbath",
            3,
            1 / 60,
            "test",
            "a: 1\n",
        )
        for original, read in zip(originals, f):
            for name, value in original.arrays().items():
                np.testing.assert_array_equal(getattr(read, name), value)
                assert getattr(read, name).dtype == value.dtype
            assert read.attrs == {"seed": original.attrs["seed"], "viscosity": 0.5}
    with h5py.File(path) as f:
        assert list(f["rollouts"]) == ["00000", "00001", "00002"]
    assert "rollouts" in run_validate(path).stdout


def test_derived_velocities_start_at_zero(tmp_path):
    rollout = make_rollout()
    velocities = rollout.particle_velocities(0.5)
    np.testing.assert_array_equal(velocities[0], 0)
    np.testing.assert_allclose(velocities[2], (rollout.positions[2] - rollout.positions[1]) / 0.5)


def corrupt(path, edit):
    with h5py.File(path, "r+") as f:
        edit(f["rollouts"])


@pytest.mark.parametrize(
    "edit, message",
    [
        (lambda g: g["00001"].__delitem__("instance"), "rollout 00001: instance: missing dataset"),
        (lambda g: g["00001"].__delitem__("shape_quats"), "rollout 00001: shape_quats: missing dataset"),
        (
            lambda g: (
                g["00000"].__delitem__("positions"),
                g["00000"].create_dataset("positions", data=np.zeros((5, 7, 2), np.float32)),
            ),
            "rollout 00000: positions: expected shape (T=5, N=7, 3) float32, got (5, 7, 2) float32",
        ),
        (
            lambda g: (
                g["00002"].__delitem__("material"),
                g["00002"].create_dataset("material", data=np.zeros(7, np.int64)),
            ),
            "rollout 00002: material: expected shape (N=7,) int8, got (7,) int64",
        ),
        (
            lambda g: g["00001"]["positions"].__setitem__((3, 4, 1), np.nan),
            "rollout 00001: positions: non-finite value nan at index (3, 4, 1)",
        ),
        (
            lambda g: g["00001"]["shape_positions"].__setitem__((0, 0, 0), np.inf),
            "rollout 00001: shape_positions: non-finite",
        ),
        (lambda g: g["00000"]["material"].__setitem__(0, 7), "rollout 00000: material: expected codes"),
        (lambda g: g.move("00001", "00004"), "rollout 00001: missing (rollout ids must be 0..R-1"),
    ],
)
def test_bad_files_fail_with_one_line_naming_file_rollout_and_field(tmp_path, edit, message):
    path = tmp_path / "train.h5"
    write(path, [make_rollout(seed=s) for s in range(3)])
    corrupt(path, edit)
    with pytest.raises(RolloutFileError) as error:
        RolloutFile(path).validate()
    assert str(error.value).startswith(str(path)) and message in str(error.value)
    result = run_validate(path)
    assert result.returncode == 2
    assert result.stderr.strip().splitlines() == [f"error: {error.value}"]


def test_truncated_file_fails_with_one_line(tmp_path):
    path = tmp_path / "train.h5"
    write(path, [make_rollout(frames=50, particles=200, seed=s) for s in range(3)])
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])
    result = run_validate(path)
    assert result.returncode == 2
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and str(path) in lines[0] and "truncated" in lines[0]


def test_a_file_of_another_format_version_is_refused_before_reading(tmp_path):
    path = tmp_path / "train.h5"
    write(path, [make_rollout(seed=0)])
    with h5py.File(path, "r+") as f:
        f.attrs["format_version"] = 2
    with pytest.raises(RolloutFileError) as error:
        RolloutFile(path)
    assert str(error.value) == f"{path}: attribute format_version: expected 1, got 2"


def test_missing_file_names_it(tmp_path):
    with pytest.raises(RolloutFileError, match="no such rollout file"):
        RolloutFile(tmp_path / "nope.h5")


def test_writer_refuses_bad_rollouts_and_keeps_the_old_file(tmp_path):
    path = tmp_path / "train.h5"
    write(path, [make_rollout()])
    before = path.read_bytes()
    bad = make_rollout(seed=1)
    bad.positions[0, 0, 0] = np.nan
    with pytest.raises(RolloutFileError, match="rollout 00001: positions: non-finite"):
        write(path, [make_rollout(), bad])
    assert path.read_bytes() == before
    assert list(tmp_path.iterdir()) == [path]


def test_interrupted_write_leaves_no_file(tmp_path):
    path = tmp_path / "valid.h5"
    with pytest.raises(KeyboardInterrupt):
        with RolloutWriter(path, env="boxbath", dt=1 / 60, generator="test") as writer:
            writer.add(make_rollout())
            raise KeyboardInterrupt
    assert not path.exists() and not list(tmp_path.iterdir())


def test_shards_are_read_as_one_split(tmp_path):
    folder = tmp_path / "boxbath"
    write(folder / "train-1-of-2.h5", [make_rollout(seed=2)])
    write(folder / "train-0-of-2.h5", [make_rollout(seed=0), make_rollout(seed=1)])
    paths = split_paths(tmp_path, "boxbath", "train")
    assert [p.name for p in paths] == ["train-0-of-2.h5", "train-1-of-2.h5"]
    rollouts = RolloutSet(paths)
    assert len(rollouts) == 3
    assert [rollouts.rollout(i).attrs["seed"] for i in range(3)] == [0, 1, 2]
    (folder / "train-1-of-2.h5").unlink()
    with pytest.raises(RolloutFileError, match="incomplete"):
        split_paths(tmp_path, "boxbath", "train")
    with pytest.raises(RolloutFileError, match="no such rollout file"):
        split_paths(tmp_path, "boxbath", "valid")
