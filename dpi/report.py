"""python -m dpi.report inputs=[<run or sweep dir>,...]: a report of finished runs, speed against error.

Writes into its run dir `report.md` (a Table-1 style table, ablation curves, speed against error with
the Pareto front, a short text per figure), `report.json` (one entry per run, the metrics.json key
names, the times re-measured here) and the PNG figures; with `docs=<file.md>` also replaces that file's
`section` and puts the figures in `<its folder>/figures/<section>/`.
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import hydra
from hydra.core.hydra_config import HydraConfig
from omegaconf import DictConfig, OmegaConf

from dpi.entry import finish, json_safe, output_dir, setup_process
from dpi.errors import UserError, exit_on_user_error
from dpi.experiments.figures import (
    ABLATIONS,
    ablation_points,
    plot_ablation,
    plot_speed_error,
    speed_error_points,
)
from dpi.experiments.runs import Run, find_runs
from dpi.experiments.tables import DIVERGED, markdown, orderings_table, results_table
from dpi.experiments.timing import time_runs
from dpi.io.atomic import write_text_atomic
from dpi.provenance import provenance, replace_section


def _command() -> str:
    overrides = HydraConfig.get().overrides.task if HydraConfig.initialized() else []
    return " ".join(["python -m dpi.report", *overrides])


# Settings a later report needs to group a run as this one did (read back by `read_report`).
SETTINGS = ("seed", "sweep_name", *(key for key, _ in ABLATIONS.values()))
PER_ROLLOUT = ("rollout_mse_per_rollout", "flex/rollout_mse_per_rollout")


ORDERINGS_TEXT = (
    "Each pair of the paper's Table 1 and heads ablation, the first with the lower error there: each cell's mean "
    "± std over its seeds of a seed's mean rollout MSE (a seed with a diverged rollout counts as diverged); it holds "
    "beyond the seeds' spread where the two cells' mean ± std do not overlap."
)


def _config(run: Run) -> dict:
    """The env and model configs that a later report builds the run's model from to time it again (none
    for a run joined from a report.json that did not keep them)."""
    if not run.has_config:
        return {}
    return {"config": {part: OmegaConf.to_container(run.config[part], resolve=True) for part in ("env", "model")}}


def run_entries(runs: list[Run], times: list[dict], made_by: str) -> list[dict]:
    """report.json's runs: what each run measured, its settings, and its times as re-measured here (or as
    the earlier report they came from measured them: `timed_by`)."""
    entries = []
    for run, timed in zip(runs, times):
        m = run.metrics
        entries.append(
            {
                "dir": str(run.dir),
                "env": run.env,
                "model": run.model,
                "overrides": run.shown_overrides,  # a later report needs what it computed, not where it ran
                "variant": run.variant,
                "as_preset": list(run.as_preset),
                "sweep": run.sweep,
                "seed": run.setting("seed"),
                "command": run.command,
                **{k: m.get(k) for k in ("rollout_mse", "rollout_mse_std", "flex/rollout_mse", "flex/rollout_mse_std")},
                **{k: m.get(k) for k in ("train_steps", "train_seconds", "checkpoint_stable")},
                **{k: m[k] for k in PER_ROLLOUT if k in m},
                "settings": {k: run.setting(k) for k in SETTINGS},
                **_config(run),
                **timed,
                "timed_by": run.timed_by or made_by,
            }
        )
    return entries


def _ablation_text(points: list[dict], ablation: str) -> str:
    key, label = ABLATIONS[ablation]
    scored = [p for p in points if p["valid"]]
    best = min(scored, key=lambda p: p["valid"][0])
    times = [p["ms_per_step"] for p in points]
    return (
        f"Rollout MSE on the simulated valid split (and FleX's rollouts where present) against {label} "
        f"(`{key}`), every other setting as the preset; lowest at {best['value']} ({best['valid'][0]:.3g} m²). "
        f"A step takes {min(times):.1f} to {max(times):.1f} ms across the points (second axis)."
    )


def _speed_text(per_env: dict[str, list[dict]]) -> str:
    parts = []
    for env, points in per_env.items():
        front = [p for p in points if p.get("front")]
        names = ", ".join(f"{p['model']}{' (' + p['variant'] + ')' if p['variant'] else ''}" for p in front)
        parts.append(f"{env}: {names}")
    return (
        "Each model and variant's valid rollout MSE against its ms per step (graph build plus model), per env; "
        "circled points and the dotted line are the Pareto front (nothing both faster and more accurate); "
        "a variant's label is left out where it would cover another's (the table below names every point). "
        "On the front: " + "; ".join(parts) + "."
    )


def report(cfg: DictConfig) -> dict:
    setup_process(int(cfg.threads))
    out = output_dir(cfg)
    found = find_runs(list(cfg.inputs))
    skipped = [run for run in found if "skipped" in run.metrics]  # a model that does not fit its scene
    runs = [run for run in found if "skipped" not in run.metrics]
    if not runs:
        raise UserError(f"inputs: every run below {list(cfg.inputs)} was skipped (not applicable)")
    times = _times(runs, cfg)
    made_by = provenance(_command(), int(cfg.threads))
    caption = made_by.replace("`", "")
    lines = [
        "# Report: rollout error and speed",
        "",
        made_by,
        "",
        _timing_text(runs, times, cfg) + " Errors come from each run's own evaluation "
        "(its metrics.json): mean ± std over rollouts and seeds, in units of 1e-2 m² as the paper's Table 1; "
        f"a rollout whose MSE is not finite or above {DIVERGED:g} m² counts as diverged, outside the mean.",
        "",
        "## Rollout MSE per env and model",
        "",
        markdown(results_table(runs, times)),
        "",
        *(
            ["Not applicable (the paper's N/A): " + "; ".join(sorted({f"{r.model} on {r.env}" for r in skipped})), ""]
            if skipped
            else []
        ),
    ]
    orderings = orderings_table(runs)
    if orderings:
        lines += ["## The paper's orderings", "", ORDERINGS_TEXT, "", markdown(orderings), ""]
    lines += ["Runs:", "", *sorted({f"- `{run.command}`" for run in runs})]
    figures = []
    for ablation in ABLATIONS:
        points = ablation_points(runs, times, ablation)
        if len(points) > 1:
            name = f"{ablation}.png"
            plot_ablation(points, ablation, out / name, caption)
            figures.append(name)
            lines += ["", f"## Ablation: {ABLATIONS[ablation][1]}", "", f"![{ablation}]({name})", ""]
            lines.append(_ablation_text(points, ablation))
    per_env = speed_error_points(runs, times)
    plot_speed_error(per_env, out / "speed_error.png", caption)
    figures.append("speed_error.png")
    speed_rows = [
        {
            "env": env,
            "model": p["model"],
            "variant": p["variant"] or "preset",
            "steps": p["steps"],
            "graph ms/step": f"{p['graph_ms']:.2f}",
            "model ms/step": f"{p['model_ms']:.2f}",
            "valid rollout MSE (x1e-2)": f"{p['mse'] / 1e-2:.3g}",
            "Pareto front": "yes" if p.get("front") else "",
        }
        for env, points in per_env.items()
        for p in points
    ]
    lines += ["", "## Speed against error", "", "![speed against error](speed_error.png)", ""]
    lines += [_speed_text(per_env), "", markdown(speed_rows), ""]
    text = "\n".join(lines)
    entries = run_entries(runs, times, made_by)
    not_applicable = [{"dir": str(run.dir), "env": run.env, "model": run.model} for run in skipped]
    write_text_atomic(out / "report.md", text)
    write_text_atomic(
        out / "report.json",
        json.dumps(json_safe({"runs": entries, "not_applicable": not_applicable}), indent=1, allow_nan=False),
    )
    if cfg.docs:
        _to_docs(Path(str(cfg.docs)), str(cfg.section), text, out, figures)
    return {"report": str(out / "report.md"), "runs": len(runs), "skipped": len(skipped), "figures": figures}


def _times(runs: list[Run], cfg: DictConfig) -> list[dict]:
    """Each run's step times, measured here in one process; an env whose runs all come from one earlier
    report keeps that report's times. Every env's models keep one timing (one process, one thread
    count), so that they compare: an env with new run dirs times its joined runs again, from their config."""
    for env in sorted({run.env for run in runs}):
        mine = [run for run in runs if run.env == env]
        joined = [run for run in mine if run.joined_from is not None]
        if len(joined) < len(mine):
            for run in joined:
                if not run.has_config:
                    raise UserError(
                        f"inputs: {run.joined_from}: its {env} runs hold no config (made by an older dpi.report), so "
                        f"they cannot be timed again beside {env}'s run dirs; give their run dirs instead"
                    )
                run.timed, run.timed_by = None, None
        elif len({run.timed_by for run in joined}) > 1:
            raise UserError(
                f"inputs: {env}'s runs come from more than one earlier report (one timing each); give one run dir "
                f"of {env} beside them, and every {env} model is timed again in this report"
            )
    for run in runs:
        if run.timed is not None and int(run.timed["threads"]) != int(cfg.threads):
            raise UserError(
                f"inputs: {run.dir} was timed at {run.timed['threads']} threads, this report at threads={cfg.threads}"
            )
    fresh = [run for run in runs if run.timed is None]
    measured = iter([])
    if fresh:
        print(f"{len(fresh)} runs: timing every model on the same frames ({cfg.timing.repeats} passes)", flush=True)
        measured = iter(time_runs(fresh, str(cfg.reference_dir), int(cfg.timing.steps), int(cfg.timing.repeats)))
    return [run.timed if run.timed is not None else next(measured) for run in runs]


def _timing_text(runs: list[Run], times: list[dict], cfg: DictConfig) -> str:
    """Where the step times come from: this report's one process, or, per env, an earlier report."""
    text = []
    timed_on = sorted({t["timed_on"] for run, t in zip(runs, times) if run.timed is None})
    if timed_on:
        text.append(
            f"Times are re-measured by this report in one process at {cfg.threads} torch thread(s), every model of "
            f"an env on the same frames ({'; '.join(timed_on)}; {cfg.timing.steps} steps, each from the "
            f"ground-truth state of its frame, median of {cfg.timing.repeats} interleaved passes), not the times "
            "the runs logged."
        )
    rebuilt = sorted({run.env for run in runs if run.joined_from is not None and run.timed is None})
    if rebuilt:
        text.append(
            f"Runs of {', '.join(rebuilt)} joined from an earlier report.json are timed on a model built from their "
            "config (untrained: the graphs come from the ground truth, so a step's work is the checkpoint's); "
            "their errors are the runs' own."
        )
    carried: dict[str, list[str]] = {}
    for run in runs:
        if run.timed_by and run.env not in carried.get(run.timed_by, []):
            carried.setdefault(run.timed_by, []).append(run.env)
    for by, envs in carried.items():
        text.append(
            f"Times of {', '.join(envs)} come from an earlier report, which timed every model of an env in one "
            f"process the same way ({by.rstrip('.')}); its errors are the runs' own, as below."
        )
    return " ".join(text)


def _to_docs(doc: Path, section: str, text: str, out: Path, figures: list[str]) -> None:
    """The report as `section` of `doc`, its figures and report.json in `<doc folder>/figures/<section>/`
    (the report.json lets a later part join: `inputs=[<that report.json>,<new runs>]`)."""
    folder = doc.parent / "figures" / section
    folder.mkdir(parents=True, exist_ok=True)
    shutil.copyfile(out / "report.json", folder / "report.json")
    for name in figures:
        shutil.copyfile(out / name, folder / name)
        text = text.replace(f"]({name})", f"](figures/{section}/{name})")
    body = text.split("\n", 1)[1].replace("\n## ", "\n### ")  # a section of the doc, under its own heading
    replace_section(doc, section, body)


@hydra.main(config_path="pkg://dpi.conf", config_name="report", version_base="1.3")
@exit_on_user_error
def main(cfg: DictConfig) -> None:
    finish(cfg, report(cfg))


if __name__ == "__main__":
    main()
