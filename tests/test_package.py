"""The built wheel holds the configs and the shipped checkpoints: installed apart from the checkout, its entry
points run from any folder."""

import json
import os
import subprocess
import sys

from tests.helpers import ROOT


def test_the_wheel_trains_and_evaluates_its_checkpoint_from_another_folder(simulated_data, tmp_path):
    wheel_dir, target, elsewhere = tmp_path / "dist", tmp_path / "site", tmp_path / "elsewhere"
    elsewhere.mkdir()
    pip = [sys.executable, "-m", "pip", "--disable-pip-version-check", "-q"]
    subprocess.run([*pip, "wheel", "--no-deps", "--no-build-isolation", str(ROOT), "-w", str(wheel_dir)], check=True)
    (wheel,) = wheel_dir.glob("dpi-*.whl")
    subprocess.run([*pip, "install", "--no-deps", "--target", str(target), str(wheel)], check=True)
    env = {**os.environ, "PYTHONPATH": str(target), "WANDB_MODE": "disabled"}
    run = [sys.executable, "-m", "dpi.train", "env=ricegrip", "debug=fast", f"paths.data_dir={simulated_data}"]
    done = subprocess.run(run + ["flex_eval=false"], cwd=elsewhere, env=env, capture_output=True, text=True)
    assert done.returncode == 0, done.stdout[-2000:] + done.stderr[-2000:]
    assert json.loads(done.stdout.strip().splitlines()[-1])["train_steps"] == 3
    where = subprocess.run(
        [sys.executable, "-c", "import dpi.configs; print(dpi.configs.CONF_DIR)"],
        cwd=elsewhere,
        env=env,
        capture_output=True,
        text=True,
        check=True,
    )
    assert where.stdout.strip().startswith(str(target))  # the package's own copy, not the checkout's conf/
    evaluate = [sys.executable, "-m", "dpi.evaluate", "ckpt=pretrained:ricegrip", f"data={simulated_data}"]
    done = subprocess.run(evaluate + ["max_rollouts=1"], cwd=elsewhere, env=env, capture_output=True, text=True)
    assert done.returncode == 0, done.stdout[-2000:] + done.stderr[-2000:]
    assert json.loads(done.stdout.strip().splitlines()[-1])["rollout_mse"] > 0  # the wheel ships its checkpoint
