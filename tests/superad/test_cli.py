"""The superad CLI: every subcommand registered with a handler, clear errors with exit status 2."""

from __future__ import annotations

from pathlib import Path

import pytest

from superad.cli import build_parser, main

SUBCOMMANDS = ("train", "evaluate", "predict", "anchors", "show", "scenes", "sweep", "report")


def _subparsers(parser):  # noqa: ANN001, ANN202
    action = next(a for a in parser._actions if a.dest == "command")
    return action.choices


def test_every_subcommand_sets_func() -> None:
    choices = _subparsers(build_parser())
    assert set(SUBCOMMANDS) <= set(choices)
    for name in SUBCOMMANDS:
        assert callable(choices[name].get_default("func")), name


def test_train_arguments_map_to_config_overrides() -> None:
    args = build_parser().parse_args(
        ["train", "--config", "smoke", "--variant", "bev", "optim.lr=1e-4", "--devices", "2", "--resume"]
    )
    assert args.config == "smoke" and args.variant == "bev" and args.overrides == ["optim.lr=1e-4"]
    assert args.devices == 2 and args.resume is True
    assert build_parser().parse_args(["train", "--resume=abc"]).resume == "abc"
    assert build_parser().parse_args(["train"]).resume is False


@pytest.mark.parametrize(
    ("argv", "needle"),
    [
        (["train", "--config", "smoke", "optim.lrr=1"], "'optim.lrr': unknown key"),
        (["train", "--config", "smoke", "--variant", "nope"], "unknown variant 'nope'"),
        (["train", "--config", "nope"], "unknown profile 'nope'"),
        (["scenes", "--config", "smoke", "data.splits.navtrain=0"], "navtrain must be > 0"),
        (["evaluate", "--checkpoint", "missing.ckpt"], "checkpoint missing.ckpt does not exist"),
        (["show", "--checkpoint", "missing.ckpt"], "checkpoint missing.ckpt does not exist"),
    ],
)
def test_bad_input_exits_2(argv: list[str], needle: str, capsys: pytest.CaptureFixture) -> None:
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert needle in err and err.startswith(f"superad {argv[0]}: error:")


def test_resume_needs_a_run(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    assert main(["train", "--config", "smoke", "--resume=nosuchrun"]) == 2
    assert "no run folder" in capsys.readouterr().err
