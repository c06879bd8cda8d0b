"""Every command in README.md and docs/*.md runs as written: each `python -m dpi.<name> ...` composes
against conf/ (Hydra's compose API, `-m` dropped, each sweep's first value), and each
`python benchmarks/<script>.py ...` names flags that the script's `--help` lists."""

from __future__ import annotations

import contextlib
import functools
import importlib.util
import io
import re
import runpy
import shlex
import sys
from unittest import mock

import pytest
from hydra.core.override_parser.overrides_parser import OverridesParser

from dpi.provenance import PROSE_WIDTH, wrap_prose
from tests.helpers import CONF, ROOT, compose_config

DOCS = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
COMMAND = re.compile(r"python (?:-m dpi\.[\w.]+|benchmarks/\w+\.py)[^`\n]*")
# What each placeholder of the docs stands for; `<a|b>` and `a|b` not listed here take their first choice.
PLACEHOLDERS = {
    "<env>": "ricegrip",
    "<Env>": "RiceGrip",
    "<model>": "dpi",
    "<experiment>": "table1_cpu",
    "<sweep>": "ablation_roots_cpu",
    "<i>": "0",
    "<k>": "2",
    "<n>": "2",
    "<R>": "2",
    "<seed>": "1",
    "<the same overrides>": "env=ricegrip",
    "<dir>": "data/flex",
    "<reference dir>": "data/flex",
    "<data dir>": "data",
    "<imported FleX data>": "data",
    "<file>": "data/ricegrip/train.h5",
    "<run>": "outputs/run",
    "<run dir>": "outputs/run",
    "<run dirs>": "outputs/run",
    "<runs>": "outputs/run",
    "<run or sweep dir>": "outputs/run",
    "<sweep dirs>": "outputs/multirun/train/table1_cpu",
    "<part dirs>": "outputs/multirun/train/table1_cpu",
    "<fluidfall part dir>": "outputs/multirun/train/table1_cpu",
    "<ckpt>": "outputs/run/checkpoints/best.ckpt",
    "<.ckpt>": "outputs/run/checkpoints/best.ckpt",
    "<checkpoint>": "outputs/run/checkpoints/best.ckpt",
    "<checkpoints>": "outputs/run/checkpoints/best.ckpt",
    "<the run's best.ckpt>": "outputs/run/checkpoints/best.ckpt",
    "<fluidshake ckpt>": "outputs/run/checkpoints/best.ckpt",
    "<ricegrip ckpt>": "outputs/run/checkpoints/best.ckpt",
    "<fluidfall>": "outputs/run/checkpoints/best.ckpt",
    "<boxbath>": "outputs/run/checkpoints/best.ckpt",
    "<fluidshake>": "outputs/run/checkpoints/best.ckpt",
    "<ricegrip>": "outputs/run/checkpoints/best.ckpt",
}


def documented_commands() -> list[tuple[str, str]]:
    """(file:line, command) of every command in the docs, as a reader would copy it."""
    found = []
    for path in DOCS:
        for number, line in enumerate(path.read_text().splitlines(), 1):
            for match in COMMAND.finditer(line.replace("\\|", "|")):
                command = re.split(r"\s+#", match.group(0))[0].strip()  # a trailing shell comment
                found.append((f"{path.relative_to(ROOT)}:{number}", command))
    return found


def filled(command: str) -> str:
    """The command with its placeholders filled in: from PLACEHOLDERS, else the first of `<a|b>`."""

    def placeholder(match: re.Match) -> str:
        name = match.group(0)
        if name in PLACEHOLDERS:
            return PLACEHOLDERS[name]
        if "|" in name:
            return name[1:-1].split("|")[0]
        raise AssertionError(f"placeholder {name} is not in tests/test_docs.py's PLACEHOLDERS")

    return re.sub(r"<[^<>]+>", placeholder, command)


def arguments(command: str) -> list[str]:
    """The command's arguments after the module or script, placeholders filled, each `a|b` choice as
    its first, optional `[...]` brackets and `...` left out."""
    tokens = []
    for token in shlex.split(filled(command).replace(",...", ""))[1:]:
        if token.startswith("[") and token.endswith("]") and "=" in token:
            token = token[1:-1]  # an optional argument, as a usage line writes it
        if token.strip("[]") not in ("...", ""):
            tokens.append(re.sub(r"\|[^,\]\s}]*", "", token))
    return tokens[2:] if tokens[:1] == ["-m"] else tokens[1:]


def first_of_sweeps(overrides: list[str]) -> list[str]:
    """Hydra overrides with `-m` dropped and each sweep (`a,b`, `range(n)`) set to its first value."""
    parsed = OverridesParser.create().parse_overrides([o for o in overrides if o != "-m"])
    return [
        f"{o.get_key_element()}={next(iter(o.sweep_string_iterator()))}" if o.is_sweep_override() else o.input_line
        for o in parsed
    ]


@functools.cache
def help_text(script: str) -> str:
    """What `python <script> --help` prints, run in this process (its imports are loaded already)."""
    printed = io.StringIO()
    with mock.patch.object(sys, "argv", [script, "--help"]), contextlib.redirect_stdout(printed):
        with pytest.raises(SystemExit) as done:
            runpy.run_path(str(ROOT / script), run_name="__main__")
    assert done.value.code == 0, f"{script} --help exited with {done.value.code}"
    return printed.getvalue()


def check(command: str) -> None:
    """Raise unless `command` runs as written (as far as composing, or the script's flags, tell)."""
    head = shlex.split(filled(command))
    if head[1] == "-m":
        module, overrides = head[2], arguments(command)
        config = CONF / f"{module.rsplit('.', 1)[-1]}.yaml"
        if not config.is_file() or not overrides:  # a plain command line of the package, or its name
            assert importlib.util.find_spec(module) is not None, f"no module {module}"
            return
        compose_config(config.stem, first_of_sweeps(overrides), return_hydra_config=True)
        return
    script = head[1]
    assert (ROOT / script).is_file(), f"no script {script}"
    listed = set(re.findall(r"--[\w-]+", help_text(script)))
    unknown = [flag for flag in re.findall(r"(?<!\S)--[\w-]+", command) if flag not in listed]
    assert not unknown, f"{script} has no flag {', '.join(unknown)}"


COMMANDS = documented_commands()


def test_the_docs_hold_commands_of_every_kind():
    kinds = {re.match(r"python (-m dpi\.\w+|benchmarks)", c).group(1) for _, c in COMMANDS}
    assert {"-m dpi.train", "-m dpi.evaluate", "-m dpi.control", "-m dpi.report", "benchmarks"} <= kinds


@pytest.mark.parametrize("where, command", COMMANDS, ids=[where for where, _ in COMMANDS])
def test_a_documented_command_runs_as_written(where, command):
    check(command)


@pytest.mark.parametrize(
    "command, problem",
    [
        ("python -m dpi.train env=ricegrip trainer.max_stepz=50", "max_stepz"),
        ("python -m dpi.train env=ricegrp", "ricegrp"),
        ("python -m dpi.control env=<env> ckpt=<ckpt> control.episodez=2", "episodez"),
        ("python -m dpi.train env=<envv>", "<envv>"),
        ("python benchmarks/step_speed.py --data <data dir> --stepz 5", "--stepz"),
    ],
)
def test_a_misspelt_key_flag_or_placeholder_fails(command, problem):
    with pytest.raises(Exception, match=re.escape(problem)):
        check(command)


def prose_lines(text: str) -> list[tuple[int, str]]:
    """(number, line) of the lines that are prose: not a table row, heading, image, marker or code, and
    not a lone inline command (which `dpi.provenance.wrap_prose` never splits)."""
    found, code = [], False
    for number, line in enumerate(text.splitlines(), 1):
        if line.startswith("```"):
            code = not code
        lone_command = re.fullmatch(r"\s*[-*]?\s*`[^`]*`[.,;:)]*", line)
        if not (code or line.startswith(("```", "|", "#", "![", "<!--")) or lone_command):
            found.append((number, line))
    return found


@pytest.mark.parametrize("page", sorted((ROOT / "docs").glob("*.md")), ids=lambda p: p.name)
def test_a_docs_page_is_a_reference(page):
    text = page.read_text()
    assert len(text.splitlines()) <= 300, f"{page.name}: {len(text.splitlines())} lines"
    long = [number for number, line in prose_lines(text) if len(line) > PROSE_WIDTH]
    assert not long, f"{page.name}: prose lines over {PROSE_WIDTH} characters: {long}"
    hashes = [h for h in re.findall(r"\b[0-9a-f]{7,40}\b", text) if re.search(r"[a-f]", h) and re.search(r"\d", h)]
    assert not hashes, f"{page.name}: commit hashes {hashes}"
    assert "Expected:" not in text and "Measured:" not in text


def test_prose_is_filled_and_commands_stay_whole():
    command = "`python -m dpi.train " + "x=1 " * 40 + "`"
    filled = wrap_prose("word " * 50 + command + " and more words")
    assert all(len(line) <= PROSE_WIDTH or line == command for line in filled.splitlines())
    assert command in filled.splitlines() and filled.split() == ("word " * 50 + command + " and more words").split()
    table = "| " + "a | " * 60
    assert wrap_prose(table) == table
