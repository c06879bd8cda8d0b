import json
import subprocess
import sys

import h5py
import numpy as np
import pytest

from dpi.io.rollouts import RolloutFile
from tests.helpers import ORIGINAL_NAMES, ROOT, needs_reference, reference_dir, write_flex_layout


def frame(env, rollout, t):
    with h5py.File(reference_dir() / f"data_{ORIGINAL_NAMES[env]}" / "valid" / str(rollout) / f"{t}.h5") as f:
        return {k: f[k][()] for k in f}


@needs_reference
def test_fluidfall_keeps_positions_velocities_and_drops(imported_data):
    with RolloutFile(imported_data / "fluidfall" / "valid.h5") as f:
        assert len(f) == 3
        rollout = f.rollout(1)
    original = frame("fluidfall", 1, 7)
    np.testing.assert_array_equal(rollout.positions[7], original["positions"])
    np.testing.assert_array_equal(rollout.velocities[7], original["velocities"])  # v_0 != 0 there
    assert np.bincount(rollout.instance).tolist() == [64, 125]
    assert (rollout.material == 0).all() and (rollout.clusters == -1).all() and rollout.num_shapes == 0


@needs_reference
def test_boxbath_cube_is_a_rigid_object_with_its_clusters(imported_data):
    with RolloutFile(imported_data / "boxbath" / "valid.h5") as f:
        rollout = f.rollout(0)
    assert (rollout.material[:64] == 1).all() and (rollout.material[64:] == 0).all()
    assert (rollout.instance[:64] == 0).all() and (rollout.instance[64:] == 1).all()
    np.testing.assert_array_equal(rollout.clusters[:64], frame("boxbath", 0, 0)["clusters"].ravel())
    assert (rollout.clusters[64:] == -1).all() and rollout.velocities is None


@needs_reference
def test_fluidshake_walls_become_boxes_that_bound_the_fluid(imported_data):
    with RolloutFile(imported_data / "fluidshake" / "valid.h5") as f:
        rollout = f.rollout(0)
    original = frame("fluidshake", 0, 100)
    np.testing.assert_array_equal(rollout.positions[100], original["positions"][:-5])
    np.testing.assert_array_equal(rollout.shape_positions[100], original["positions"][-5:])
    np.testing.assert_array_equal(rollout.shape_quats[100], original["shape_quats"])
    width = rollout.attrs["box_width"]
    assert width == pytest.approx(original["scene_params"][6])
    np.testing.assert_allclose(rollout.shape_half_extents[0], [width / 2, 0.0125, 0.1], rtol=1e-6)
    # before the first splash, the inner faces of the left and right walls bound the fluid in x
    inner_left = rollout.shape_positions[:30, 1, 0] + rollout.shape_half_extents[1, 0]
    inner_right = rollout.shape_positions[:30, 2, 0] - rollout.shape_half_extents[2, 0]
    x = rollout.positions[:30, :, 0]
    assert (x.min(1) > inner_left - 0.01).all() and (x.max(1) < inner_right + 0.01).all()


@needs_reference
def test_ricegrip_keeps_rest_positions_clusters_and_parameters(imported_data):
    with RolloutFile(imported_data / "ricegrip" / "valid.h5") as f:
        rollout = f.rollout(2)
    original = frame("ricegrip", 2, 30)
    n = rollout.num_particles
    np.testing.assert_array_equal(rollout.rest_positions[30], original["positions"][:n, :3])
    np.testing.assert_array_equal(rollout.positions[30], original["positions"][:n, 3:])
    np.testing.assert_array_equal(rollout.shape_positions[30], original["positions"][n:, 3:])
    assert (rollout.material == 2).all() and len(np.unique(rollout.clusters)) == 30
    params = original["scene_params"]
    assert rollout.attrs["cluster_stiffness"] == pytest.approx(params[3])
    assert rollout.attrs["cluster_plastic_threshold"] == pytest.approx(params[4] / 1000)
    assert rollout.attrs["cluster_plastic_creep"] == pytest.approx(params[5])
    np.testing.assert_array_equal(rollout.shape_half_extents, np.float32([[0.15, 0.8, 0.15]] * 2))


@needs_reference
@pytest.mark.parametrize("env", ["fluidfall", "boxbath", "fluidshake", "ricegrip"])
def test_every_env_imports_through_the_cli_and_validates(env, tmp_path):
    src = reference_dir() / f"data_{ORIGINAL_NAMES[env]}"
    result = import_cli(src, env, tmp_path)
    result.check_returncode()
    summary = json.loads(result.stdout.strip().splitlines()[-1])
    assert summary["rollouts"] == 3 and summary["env"] == env
    assert summary["shapes"] == {"fluidfall": 0, "boxbath": 0, "fluidshake": 5, "ricegrip": 2}[env]
    check = subprocess.run(
        [sys.executable, "-m", "dpi.io.validate", summary["files"][0]],
        cwd=ROOT,
        capture_output=True,
        text=True,
        check=True,
    )
    assert json.loads(check.stdout)["rollouts"] == 3
    metrics = list((tmp_path / "outputs").rglob("metrics.json"))
    assert len(metrics) == 1 and json.loads(metrics[0].read_text()) == summary


def import_cli(src, env, tmp_path) -> subprocess.CompletedProcess:
    """`python -m dpi.import_flex` of `src` into `<tmp_path>/data`."""
    command = ["dpi.import_flex", f"src={src}", f"env={env}", f"out={tmp_path / 'data'}", f"paths.root_dir={tmp_path}"]
    return subprocess.run([sys.executable, "-m", *command], cwd=ROOT, capture_output=True, text=True)


def simulated_layout(tmp_path, simulated_data):
    """Simulated FluidFall rollouts (189 particles, 121 frames, as FleX's) in the original layout."""
    with (
        RolloutFile(simulated_data / "fluidfall" / "train.h5") as f,
        RolloutFile(simulated_data / "fluidfall" / "valid.h5") as g,
    ):
        rollouts = [*f, *g]
    return write_flex_layout(rollouts, tmp_path / "data_FluidFall", 1 / 60), rollouts


def test_a_simulated_rollout_in_the_original_layout_imports_unchanged(tmp_path, simulated_data):
    src, rollouts = simulated_layout(tmp_path, simulated_data)
    result = import_cli(src, "fluidfall", tmp_path)
    result.check_returncode()
    assert json.loads(result.stdout.strip().splitlines()[-1])["rollouts"] == len(rollouts)
    with RolloutFile(tmp_path / "data" / "fluidfall" / "valid.h5") as f:
        for original, imported in zip(rollouts, f):
            np.testing.assert_array_equal(imported.positions, original.positions)
            np.testing.assert_array_equal(imported.instance, np.repeat([0, 1], [64, 125]))


def broken_copy(tmp_path, simulated_data, edit):
    src, _ = simulated_layout(tmp_path, simulated_data)
    edit(src / "valid")
    return src


@pytest.mark.parametrize(
    "edit, message",
    [
        (lambda v: (v / "1" / "57.h5").unlink(), "valid/1: missing frame files ['57.h5']"),
        (
            lambda v: _rewrite(v / "2" / "3.h5", "positions", np.zeros((189, 2), np.float32)),
            "valid/2/3.h5: positions: expected shape (189, 3) as in frame 0, got (189, 2)",
        ),
        (
            lambda v: [_rewrite(v / "0" / f"{t}.h5", "positions", np.zeros((150, 3), np.float32)) for t in range(121)],
            "valid/0/0.h5: positions: 150 particles do not split into the objects [64, 125]",
        ),
        (
            lambda v: _rewrite(v / "0" / "0.h5", "positions", np.zeros((150, 3), np.float32)),
            "valid/0/1.h5: positions: expected shape (150, 3) as in frame 0, got (189, 3)",
        ),
        (lambda v: (v / "0" / "9.h5").write_bytes(b"not hdf5"), "valid/0/9.h5: unreadable frame file"),
    ],
)
def test_bad_original_layout_fails_with_one_line(tmp_path, simulated_data, edit, message):
    src = broken_copy(tmp_path, simulated_data, edit)
    result = import_cli(src, "fluidfall", tmp_path)
    assert result.returncode == 2
    lines = [line for line in result.stderr.splitlines() if line.startswith("error:")]
    assert len(lines) == 1 and message in lines[0], result.stderr
    assert "Traceback" not in result.stderr
    assert not (tmp_path / "data" / "fluidfall" / "valid.h5").exists()


def _rewrite(path, name, value):
    with h5py.File(path, "r+") as f:
        del f[name]
        f.create_dataset(name, data=value)
