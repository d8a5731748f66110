"""Copies of result files quoted in a README between markers, so a README's tables cannot go stale.

A results file ``docs/results/<name>`` (written by a command: ``make bench``, a finished study) is quoted
in the README between two HTML comments::

    <!-- <name>: BEGIN (a copy of docs/results/<name>, written by `<command>`) -->
    ...the file, verbatim...
    <!-- <name>: END -->

The command that writes the file refreshes the copy (``replace_readme_copy``), and a test compares every
quoted copy with its file (``quoted_names`` + ``readme_copy``).
"""

from __future__ import annotations

import re
from pathlib import Path

_BEGIN = re.compile(r"^<!-- (?P<name>[^\s:]+): BEGIN\b[^\n]*-->$", flags=re.M)


def begin_marker(name: str, command: str) -> str:
    """The opening comment of the copy of ``docs/results/<name>`` written by ``command``."""
    return f"<!-- {name}: BEGIN (a copy of docs/results/{name}, written by `{command}`) -->"


def end_marker(name: str) -> str:
    """The closing comment of the copy of ``docs/results/<name>``."""
    return f"<!-- {name}: END -->"


def quoted_names(readme: str) -> list[str]:
    """The results files the README quotes, in order of appearance."""
    return [m["name"] for m in _BEGIN.finditer(readme)]


def _span(readme: str, name: str) -> tuple[int, int]:
    """(start of the copy, start of the END marker) of ``name``; ValueError unless both appear once."""
    begins = [m for m in _BEGIN.finditer(readme) if m["name"] == name]
    end = end_marker(name)
    if len(begins) != 1 or readme.count(end) != 1:
        raise ValueError(
            f"README must hold the markers of {name!r} once each: "
            f"{begin_marker(name, '...')!r} and {end!r} (found {len(begins)} and {readme.count(end)})"
        )
    start = begins[0].end() + 1  # the copy begins on the line after the marker
    stop = readme.index(end, begins[0].end())
    if stop < start - 1:
        raise ValueError(f"README: the END marker of {name!r} comes before its BEGIN marker")
    return start, stop


def readme_copy(readme: str, name: str) -> str:
    """The copy of ``docs/results/<name>`` quoted in the README (between its markers)."""
    start, stop = _span(readme, name)
    return readme[start:stop] if stop >= start else ""


def refresh_readme_copy(readme: Path, name: str, text: str) -> None:
    """Rewrite the README file ``readme`` with its quoted copy of ``name`` replaced by ``text``."""
    readme.write_text(replace_readme_copy(readme.read_text(), name, text))


def replace_readme_copy(readme: str, name: str, text: str) -> str:
    """The README with the quoted copy of ``name`` replaced by ``text`` (its markers kept)."""
    start, stop = _span(readme, name)
    if text and not text.endswith("\n"):
        text += "\n"
    return readme[:start] + text + readme[stop:]
