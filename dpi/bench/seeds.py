"""Each preset over seeds: the validation its checkpoint rule kept, the errors of that checkpoint, the spread.

Each run dir is a finished `dpi.train` run (`metrics.json`, `.hydra/`, `csv/`). Per run: its env and
seed, every validation's selection value from the CSV log (`select_on`, measured on
`task.rollouts_per_validation` valid rollouts), the validation `best.ckpt` holds and whether it was
stable, and the valid and FleX rollout MSE of `metrics.json`. Where the run kept every validation's
checkpoint (`checkpoints/validations/step=<N>.ckpt`: trained with `callbacks=keep_validations`) each
of them is also rolled out on more valid rollouts and on the FleX rollouts (stored in
`rollout_mse.json` beside them, read back later), and a table adds what each rule keeps:
`StableCheckpoint` as configured by default (only a neighbour that is not finite rules a validation
out), at a factor of 10 and of 100, the last validation, and the default rule on the wider valid
rollouts.
"""

from __future__ import annotations

import csv
import json
import math
import re
import textwrap
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import torch  # noqa: E402

from dpi.configs import compose_config  # noqa: E402
from dpi.experiments.checkpoint_metrics import evaluate  # noqa: E402
from dpi.experiments.runs import read_run  # noqa: E402
from tasks.selection import kept_validation  # noqa: E402

RULES = {  # rule -> which validation it keeps, from the selection values
    "only non-finite neighbours rule out (the default)": lambda values: kept_validation(values, math.inf),
    "stable 10x (the default before)": lambda values: kept_validation(values, 10.0),
    "stable 100x": lambda values: kept_validation(values, 100.0),
    "last": lambda values: len(values) - 1,
}


def validations(run: Path, monitor: str) -> list[tuple[int, float]]:
    """(step, value) of every validation in the run's CSV log."""
    rows = csv.DictReader((run / "csv" / "metrics.csv").open())
    return [(int(r["step"]), float(r[monitor])) for r in rows if r.get(monitor)]


def saved_checkpoints(run: Path) -> dict[int, Path]:
    """The checkpoint of every validation, by the step it was saved at, where the run kept them."""
    found = {}
    for path in (run / "checkpoints" / "validations").glob("step=*.ckpt"):
        found[int(re.search(r"step=(\d+)", path.name).group(1))] = path
    return found


def rollout_mse(ckpt: Path, overrides: list[str], threads: int) -> float | None:
    """`dpi.evaluate`'s rollout MSE of a validation's checkpoint, stored beside the checkpoints
    (`rollout_mse.json`, by file and overrides) so a second run of this script reads it back."""
    store = ckpt.parent / "rollout_mse.json"
    known = json.loads(store.read_text()) if store.is_file() else {}
    key = " ".join([ckpt.name, *overrides])
    if key not in known:
        cfg = compose_config("evaluate", [f"ckpt='{ckpt}'", f"threads={threads}", *overrides])
        known[key] = evaluate(cfg)["rollout_mse"]
        store.write_text(json.dumps(known, indent=1))
    return known[key]


def measure(folder: Path, reference: Path | None, valid_rollouts: int, threads: int) -> dict:
    run = read_run(folder)
    history = validations(folder, str(run.setting("select_on")))
    kept_step = torch.load(folder / "checkpoints" / "best.ckpt", map_location="cpu", weights_only=False)["global_step"]
    out = {
        "run": folder,
        "env": run.env,
        "recipe": run.variant or "as typed",  # what the run changed beyond env and seed
        "seed": int(run.setting("seed")),
        "steps": [s for s, _ in history],
        "values": [v for _, v in history],
        "kept": min(range(len(history)), key=lambda i: abs(history[i][0] + 1 - kept_step)),
        "stable": run.metrics.get("checkpoint_stable"),
        "valid": run.metrics.get("rollout_mse"),
        "flex": run.metrics.get("flex/rollout_mse"),
        "command": run.command,
    }
    saved = saved_checkpoints(folder)
    if saved and len(saved) >= len(history):
        # a validation's checkpoint is saved at the step after the one it was logged at
        ckpts = [saved[min(saved, key=lambda s: abs(s - step - 1))] for step in out["steps"]]
        data = [f"data='{run.data_dir}'", "split=valid", f"max_rollouts={valid_rollouts}"]
        out["valid_each"] = [rollout_mse(c, data, threads) for c in ckpts]
        if reference is not None:
            out["flex_each"] = [rollout_mse(c, ["flex=true", f"reference_dir={reference}"], threads) for c in ckpts]
    return out


def seed_label(result: dict) -> str:
    """`seed k`, and the recipe where the run changed one."""
    return f"seed {result['seed']}" + ("" if result["recipe"] == "as typed" else f", {result['recipe']}")


def label(result: dict) -> str:
    """`env (seed)`, and the recipe where the run changed one."""
    recipe = "" if result["recipe"] == "as typed" else f", {result['recipe']}"
    return f"{result['env']} ({result['seed']}{recipe})"


def number(value: float | None) -> str:
    return "diverged" if value is None else f"{value:.3g}"


def runs_table(results: list[dict]) -> str:
    lines = [
        "| env (seed) | validations | best.ckpt: step (selection MSE) | stable | valid rollout MSE | FleX rollout MSE "
        "|",
        "| --- | ---: | --- | --- | ---: | ---: |",
    ]
    for r in results:
        k = r["kept"]
        lines.append(
            f"| {label(r)} | {len(r['values'])} | {r['steps'][k]} ({number(r['values'][k])}) "
            f"| {'yes' if r['stable'] else 'no'} | {number(r['valid'])} | {number(r['flex'])} |"
        )
    return "\n".join(lines)


def spread_table(results: list[dict]) -> str:
    """Per env and recipe: each seed's errors and the largest over the smallest."""
    lines = [
        "| env | recipe | seeds | valid rollout MSE | max / min | FleX rollout MSE | max / min |",
        "| --- | --- | --- | --- | ---: | --- | ---: |",
    ]
    for env, recipe in dict.fromkeys((r["env"], r["recipe"]) for r in results):
        mine = [r for r in results if (r["env"], r["recipe"]) == (env, recipe)]
        cells = []
        for key in ("valid", "flex"):
            values = [r[key] for r in mine]
            finite = [v for v in values if v is not None]
            ratio = f"{max(finite) / min(finite):.1f}x" if len(finite) == len(values) > 1 else ""
            cells += [" / ".join(number(v) for v in values), ratio]
        seeds = ", ".join(str(r["seed"]) for r in mine)
        lines.append(f"| {env} | {recipe} | {seeds} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def rules_table(results: list[dict], valid_rollouts: int) -> str:
    """What each rule keeps, for the runs that saved every validation: the valid and FleX rollout MSE of
    the checkpoint it picks."""
    measured = [r for r in results if "valid_each" in r]
    if not measured:
        return ""
    wider = f"the default on {valid_rollouts} valid rollouts"  # what selecting on more rollouts would keep
    head = " | ".join([*RULES, wider])
    lines = [f"| env (seed) | {head} |", "| --- |" + " --- |" * (len(RULES) + 1)]
    for r in measured:
        cells = []
        for i in [pick(r["values"]) for pick in RULES.values()] + [kept_validation(r["valid_each"], math.inf)]:
            flex = f", FleX {number(r['flex_each'][i])}" if "flex_each" in r else ""
            cells.append(f"step {r['steps'][i]}: {number(r['valid_each'][i])}{flex}")
        lines.append(f"| {label(r)} | " + " | ".join(cells) + " |")
    return f"Each rule's checkpoint rolled out on {valid_rollouts} valid rollouts (and FleX's):\n\n" + "\n".join(lines)


def plot(results: list[dict], path: Path, caption: str) -> None:
    envs = list(dict.fromkeys(r["env"] for r in results))
    fig, axes = plt.subplots(1, len(envs), figsize=(3.4 * len(envs), 3.4), squeeze=False)
    for ax, env in zip(axes[0], envs):
        for n, r in enumerate(x for x in results if x["env"] == env):
            colour = f"C{n}"
            ax.semilogy(r["steps"], r["values"], "o-", color=colour, ms=3, lw=1, label=f"{seed_label(r)}: selection")
            if "flex_each" in r:
                ax.semilogy(
                    r["steps"], r["flex_each"], "x--", color=colour, ms=4, lw=0.8, label=f"{seed_label(r)}: FleX"
                )
            k = r["kept"]
            ax.semilogy([r["steps"][k]], [r["values"][k]], "*", color=colour, ms=12, mec="k")
        ax.set_title(env, fontsize=10)
        ax.set_xlabel("training step")
        ax.legend(fontsize=6)
    axes[0][0].set_ylabel("rollout MSE (m$^2$); star: kept")
    fig.text(0.01, 0.01, textwrap.fill(caption, 200), fontsize=6)
    fig.tight_layout(rect=(0, 0.08, 1, 1))
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
