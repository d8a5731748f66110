"""Bad checkpoint files end in one line naming the file; checkpoints are written beside themselves."""

from __future__ import annotations

import argparse
import errno
from collections.abc import Callable
from pathlib import Path

import pytest
import torch

from superad.cli import main
from superad.config import load_config


def _valid_looking(path: Path) -> Path:
    torch.save({"state_dict": {"w": torch.zeros(256, 256)}, "hyper_parameters": {"config": {}}}, path)
    return path


def _truncated(tmp_path: Path) -> Path:
    path = _valid_looking(tmp_path / "last.ckpt")
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])  # what a full disk left behind on a cross-device move
    return path


def _foreign_pickle(tmp_path: Path) -> Path:
    path = tmp_path / "model.ckpt"
    torch.save({"state_dict": {}, "args": argparse.Namespace(lr=1e-3)}, path)  # needs a full unpickler
    return path


def _other_torch_file(tmp_path: Path) -> Path:
    path = tmp_path / "weights.pt"
    torch.save({"w": torch.ones(3)}, path)
    return path


def _text(tmp_path: Path) -> Path:
    path = tmp_path / "notes.ckpt"
    path.write_text("epoch: 3\n")
    return path


def _empty(tmp_path: Path) -> Path:
    path = tmp_path / "empty.ckpt"
    path.write_bytes(b"")
    return path


def _folder(tmp_path: Path) -> Path:
    path = tmp_path / "checkpoints"
    path.mkdir()
    return path


CASES = {
    "truncated": (_truncated, "is truncated or not a torch checkpoint"),
    "text file": (_text, "is truncated or not a torch checkpoint"),
    "foreign pickle": (_foreign_pickle, "holds pickled Python objects"),
    "other torch file": (_other_torch_file, "is not a superad checkpoint"),
    "empty": (_empty, "is empty"),
    "directory": (_folder, "is a directory"),
    "missing": (lambda tmp: tmp / "nope.ckpt", "does not exist"),
}


@pytest.mark.parametrize("case", list(CASES))
def test_a_bad_checkpoint_is_one_line_naming_the_file(
    case: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    make, says = CASES[case]
    path = make(tmp_path)
    status = main(["evaluate", "--checkpoint", str(path)])
    err = capsys.readouterr().err
    assert status == 2
    assert err.count("\n") == 1 and err.startswith("superad evaluate: error: "), err
    assert str(path) in err and says in err
    assert "weights_only" not in err  # never the advice to unpickle an untrusted file


def test_checkpoints_are_staged_in_their_own_folder(
    tmp_path: Path, spy_mkstemp: Callable[[], list[Path]]
) -> None:
    """The trainer's checkpoint IO creates its temporary file beside the checkpoint, never in /tmp."""
    from superad.evaluation.validation import EPDMSValidation
    from superad.training import build_trainer

    cfg = load_config("smoke", variant="bev")
    trainer, _ = build_trainer(cfg, "run", tmp_path, [], EPDMSValidation(cfg, None))
    staged = spy_mkstemp()
    target = tmp_path / "checkpoints" / "last.ckpt"
    trainer.strategy.checkpoint_io.save_checkpoint({"epoch": 1}, target)
    assert staged == [target.parent]
    assert torch.load(target, weights_only=True) == {"epoch": 1}


def test_a_failed_checkpoint_write_keeps_the_previous_one(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    from superad.checkpoints import AtomicCheckpointIO

    io = AtomicCheckpointIO()
    target = tmp_path / "checkpoints" / "last.ckpt"
    io.save_checkpoint({"epoch": 0}, target)

    def full_disk(obj: object, handle: object) -> None:
        handle.write(b"PK\x03\x04 half a checkpoint")  # type: ignore[attr-defined]
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(torch, "save", full_disk)
    with pytest.raises(OSError) as raised:
        io.save_checkpoint({"epoch": 1}, target)
    assert raised.value.filename == str(target)
    assert torch.load(target, weights_only=True) == {"epoch": 0}
    assert [p.name for p in target.parent.iterdir()] == ["last.ckpt"]
