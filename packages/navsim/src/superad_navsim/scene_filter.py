"""NAVSIM's SceneFilter (navsim/common/dataclasses.py) and the scene-filter YAMLs / token lists it comes from.

The YAMLs under navsim/planning/script/config/common/train_test_split/scene_filter/ (navtrain, navtest,
navhard_two_stage, navsafe_two_stage, ...) are flat mappings of scalars and block lists of scalars.
`read_scene_filter_yaml` reads exactly that subset (no yaml dependency) and rejects anything else with
the file and line, so a filter is never half-read.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, fields
from pathlib import Path


@dataclass(frozen=True)
class SceneFilter:
    """Which scenes to build from a split's logs (NAVSIM's SceneFilter fields, same defaults)."""

    num_history_frames: int = 4
    """Frames up to and including the current one (t = -1.5 .. 0 s at 2 Hz)."""
    num_future_frames: int = 10
    """Frames after the current one (navtest / navtrain 10, navhard 8, navsafe 16)."""
    frame_interval: int | None = None
    """Stride between scene starts in frames; None means one scene length (no overlap)."""
    has_route: bool = True
    """Skip scenes whose current frame has no roadblock ids."""
    max_scenes: int | None = None
    """Stop after this many scenes (None: all)."""
    log_names: tuple[str, ...] | None = None
    """Only these logs (file stem) when set."""
    tokens: tuple[str, ...] | None = None
    """Only scenes whose current-frame token is listed, when set."""
    include_synthetic_scenes: bool = False
    """Stage-2 synthetic scenes are requested (`synthetic.load_synthetic_scenes` reads them)."""
    synthetic_scene_tokens: tuple[str, ...] | None = None
    """Only these synthetic scenes (their initial token) when set."""
    reactive_synthetic_initial_tokens: tuple[str, ...] | None = None
    """navhard two-stage: reactive stage-2 tokens (kept for reporting)."""
    non_reactive_synthetic_initial_tokens: tuple[str, ...] | None = None
    """navhard two-stage: non-reactive stage-2 tokens (kept for reporting)."""

    def __post_init__(self) -> None:
        if self.num_history_frames < 1:
            raise ValueError(f"SceneFilter.num_history_frames must be >= 1, got {self.num_history_frames}")
        if self.num_future_frames < 0:
            raise ValueError(f"SceneFilter.num_future_frames must be >= 0, got {self.num_future_frames}")
        if self.frame_interval is None:
            object.__setattr__(self, "frame_interval", self.num_frames)
        if self.frame_interval < 1:
            raise ValueError(f"SceneFilter.frame_interval must be >= 1, got {self.frame_interval}")

    @property
    def num_frames(self) -> int:
        """Frames per scene."""
        return self.num_history_frames + self.num_future_frames

    def with_tokens(self, tokens: list[str] | tuple[str, ...]) -> SceneFilter:
        """The same filter restricted to `tokens`."""
        kwargs = {f.name: getattr(self, f.name) for f in fields(self)}
        kwargs["tokens"] = tuple(tokens)
        return SceneFilter(**kwargs)


_INT_FIELDS = {"num_history_frames", "num_future_frames", "frame_interval", "max_scenes"}
_BOOL_FIELDS = {"has_route", "include_synthetic_scenes"}
_LIST_FIELDS = {
    "log_names",
    "tokens",
    "synthetic_scene_tokens",
    "reactive_synthetic_initial_tokens",
    "non_reactive_synthetic_initial_tokens",
}
#: Keys of the YAMLs that configure hydra, not the filter.
_IGNORED_KEYS = {"_target_", "_convert_", "all_mapping"}


def _scalar(text: str) -> str | None:
    text = text.strip()
    if text in ("", "null", "~", "None"):
        return None
    if len(text) >= 2 and text[0] == text[-1] and text[0] in "'\"":
        return text[1:-1]
    return text


def _parse_yaml_subset(path: Path) -> dict[str, object]:
    """A flat `key: scalar` / `key:` + `- item` mapping, as NAVSIM's scene-filter YAMLs are written."""
    out: dict[str, object] = {}
    current: str | None = None
    for lineno, raw in enumerate(path.read_text(encoding="utf-8").splitlines(), start=1):
        line = raw.split(" #", 1)[0].rstrip() if not raw.lstrip().startswith("#") else ""
        if not line.strip():
            continue
        item = re.fullmatch(r"\s*-\s+(.*)", line)
        if item:
            if current is None or not isinstance(out.get(current), list):
                raise ValueError(f"{path}:{lineno}: list item outside a list: {raw.strip()!r}")
            value = _scalar(item.group(1))
            if value is None:
                raise ValueError(f"{path}:{lineno}: empty list item")
            out[current].append(value)  # type: ignore[union-attr]
            continue
        m = re.fullmatch(r"['\"]?([A-Za-z_][A-Za-z0-9_]*)['\"]?\s*:\s*(.*)", line)
        if not m or line[0].isspace():
            raise ValueError(f"{path}:{lineno}: not a flat 'key: value' scene-filter line: {raw.strip()!r}")
        key, rest = m.group(1), m.group(2)
        if key in out:
            raise ValueError(f"{path}:{lineno}: duplicate key {key!r}")
        if rest.strip() == "":
            out[key] = []
            current = key
        elif rest.strip() == "[]":
            out[key] = []
            current = None
        else:
            if rest.strip().startswith(("[", "{")):
                raise ValueError(f"{path}:{lineno}: inline collections are not supported: {rest.strip()!r}")
            out[key] = _scalar(rest)
            current = None
    return out


def read_scene_filter_yaml(path: str | Path) -> SceneFilter:
    """A `SceneFilter` from one of NAVSIM's scene-filter YAMLs."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"scene filter YAML not found: {path}")
    raw = _parse_yaml_subset(path)
    known = {f.name for f in fields(SceneFilter)}
    kwargs: dict[str, object] = {}
    for key, value in raw.items():
        if key in _IGNORED_KEYS:
            continue
        if key not in known:
            raise ValueError(f"{path}: unknown SceneFilter field {key!r}")
        if key in _LIST_FIELDS:
            if value is None:
                kwargs[key] = None
            elif not isinstance(value, list):
                raise ValueError(f"{path}: field {key!r} must be a list, got {value!r}")
            else:
                kwargs[key] = tuple(str(v) for v in value)
        elif key in _INT_FIELDS:
            if isinstance(value, list):
                raise ValueError(f"{path}: field {key!r} must be an integer, got a list")
            try:
                kwargs[key] = None if value is None else int(value)  # type: ignore[arg-type]
            except ValueError as exc:
                raise ValueError(f"{path}: field {key!r} must be an integer, got {value!r}") from exc
        elif key in _BOOL_FIELDS:
            if str(value).lower() not in ("true", "false"):
                raise ValueError(f"{path}: field {key!r} must be true or false, got {value!r}")
            kwargs[key] = str(value).lower() == "true"
    return SceneFilter(**kwargs)  # type: ignore[arg-type]


def read_token_list(path: str | Path) -> tuple[str, ...]:
    """Scene tokens from a text file: one per line, or YAML-style `- token` lines; '#' starts a comment."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"token list not found: {path}")
    tokens = []
    for lineno, raw in enumerate(path.read_text(encoding="utf-8").splitlines(), start=1):
        line = raw.split("#", 1)[0].strip()
        if not line:
            continue
        line = _scalar(line[1:]) if line.startswith("-") else _scalar(line)
        if not line or not re.fullmatch(r"[0-9A-Za-z_-]+", line):
            raise ValueError(f"{path}:{lineno}: not a scene token: {raw.strip()!r}")
        tokens.append(line)
    return tuple(tokens)
