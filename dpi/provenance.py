"""Where a measured figure comes from: the command, the date and the hardware, for docs and reports."""

from __future__ import annotations

import datetime
import platform
import re
import sys
from collections.abc import Callable
from pathlib import Path

import torch


def cpu_model() -> str:
    """The CPU's model name (from /proc/cpuinfo where there is one)."""
    info = Path("/proc/cpuinfo")
    if info.is_file():
        match = re.search(r"^model name\s*:\s*(.+)$", info.read_text(), re.M)
        if match:
            return match.group(1).strip()
    return platform.processor() or platform.machine()


def hardware(threads: int | str | None = None) -> str:
    """`<CPU model>, <n> threads` (torch's thread count unless given), and the GPU where one is used."""
    count = threads if threads is not None else torch.get_num_threads()
    text = f"{cpu_model()}, {count} thread{'' if str(count) == '1' else 's'}"  # count may be "1 and 2"
    if torch.cuda.is_available():
        text += f"; GPU {torch.cuda.get_device_name(0)}"
    return text


def provenance(command: str | None = None, threads: int | str | None = None) -> str:
    """One Markdown line: the command that made a figure, today's date and the hardware."""
    command = command or " ".join(["python", *sys.argv])
    return f"Made by `{command}` on {datetime.date.today().isoformat()}, {hardware(threads)}."


def shown_command(script: str, placeholders: dict[str, str], other: Callable[[str], str] | None = None) -> str:
    """`python <script>` with this process's arguments, the value after each flag in `placeholders`
    written as its placeholder (a path on one machine means nothing in the docs), and every other
    argument as `other` writes it (unchanged by default: lists of paths name their own placeholder)."""
    other = other or (lambda arg: arg)
    shown = [
        placeholders[before] if before in placeholders else other(arg) for before, arg in zip(sys.argv, sys.argv[1:])
    ]
    return " ".join(["python", script, *shown])


PROSE_WIDTH = 120  # characters per line of prose in docs/ (tables, code and a lone command may be longer)


def wrap_prose(text: str, width: int = PROSE_WIDTH) -> str:
    """Markdown with its prose lines (and list items) filled to `width`; tables, headings, images and
    code blocks as they are. An inline code span is never split, so a command stays on one line."""
    out, code = [], False
    for line in text.splitlines():
        if line.startswith("```"):
            code = not code
        lead = line[: len(line) - len(line.lstrip())]
        if code or line.startswith(("```", "|", "#", "![", "<!--")) or len(line) <= width or len(lead) >= 4:
            out.append(line)  # also an indented code block (four spaces)
            continue
        indent = lead + ("  " if line.lstrip().startswith(("- ", "* ")) else "")
        words, current = re.findall(r"[^\s`]*`[^`]*`[^\s`]*|\S+", line), lead
        for word in words:
            if current.strip() and len(current) + 1 + len(word) > width:
                out.append(current)
                current = indent + word
            else:
                current = f"{current} {word}" if current.strip() else current + word
        out.append(current)
    return "\n".join(out)


def replace_section(path: Path, name: str, body: str) -> None:
    """Put `body` (its prose filled to PROSE_WIDTH) between the `<!-- name:begin -->` and
    `<!-- name:end -->` lines of a Markdown file (appended at the end when the markers are not there
    yet); the rest of the file is kept."""
    begin, end = f"<!-- {name}:begin -->", f"<!-- {name}:end -->"
    text = path.read_text() if path.exists() else ""
    block = f"{begin}\n{wrap_prose(body.strip())}\n{end}"
    if begin in text and end in text:
        text = text[: text.index(begin)] + block + text[text.index(end) + len(end) :]
    else:
        text = text.rstrip() + ("\n\n" if text else "") + block + "\n"
    path.write_text(text)
