"""What a user can get wrong ends in one line on stderr with exit 2; --debug / SUPERAD_DEBUG=1 shows the
traceback; a bug says it is one (exit 1)."""

from __future__ import annotations

import errno
import os
import shutil
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest

from superad.cli import main
from superad.errors import describe


def _one_line(err: str, command: str) -> str:
    """The error line that ends stderr (progress and log lines may come before it), with no traceback."""
    assert "Traceback" not in err, err
    last = err.rstrip("\n").splitlines()[-1]
    assert last.startswith(f"superad {command}: error: "), err
    return last


def test_a_bad_config_key_is_one_line(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["train", "--config", "smoke", "trainer.max_epoch=2"]) == 2
    assert "max_epoch" in _one_line(capsys.readouterr().err, "train")


def test_debug_shows_the_traceback(monkeypatch: pytest.MonkeyPatch) -> None:
    from superad.config import ConfigError

    with pytest.raises(ConfigError):
        main(["--debug", "train", "--config", "smoke", "trainer.max_epoch=2"])
    monkeypatch.setenv("SUPERAD_DEBUG", "1")
    with pytest.raises(ConfigError):
        main(["train", "--config", "smoke", "trainer.max_epoch=2"])


def test_a_full_disk_names_the_path_and_the_fix() -> None:
    line, status = describe(OSError(errno.ENOSPC, "No space left on device", "/data/runs/train/x/last.ckpt"))
    assert status == 2
    assert line.startswith("/data/runs/train/x/last.ckpt: no space left on the device; free space")


def test_a_bug_says_so_and_how_to_see_it() -> None:
    line, status = describe(KeyError("anchors"))
    assert status == 2  # a LookupError: a name the user gave that does not exist
    line, status = describe(ZeroDivisionError("division by zero"))
    assert status == 1
    assert line == (
        "internal error ZeroDivisionError: division by zero (--debug or SUPERAD_DEBUG=1 shows the traceback)"
    )


def test_a_dead_tracking_server_fails_fast(
    monkeypatch: pytest.MonkeyPatch, smoke_args: list[str], capsys: pytest.CaptureFixture[str]
) -> None:
    """A dead http:// server (a closed loopback port) is reported in seconds, not after minutes of retries."""
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        port = probe.getsockname()[1]  # closed again when the block ends: nothing listens there
    monkeypatch.setenv("MLFLOW_TRACKING_URI", f"http://127.0.0.1:{port}")
    start = time.monotonic()
    assert main(["train", *smoke_args]) == 2
    assert time.monotonic() - start < 20
    err = _one_line(capsys.readouterr().err, "train")
    assert f"MLflow tracking server http://127.0.0.1:{port} does not answer" in err


def test_an_unsupported_accelerator_is_one_line(
    smoke_args: list[str], capsys: pytest.CaptureFixture[str]
) -> None:
    import torch

    if torch.cuda.is_available():
        pytest.skip("this machine has a GPU")
    assert main(["train", *smoke_args, "trainer.accelerator=gpu"]) == 2
    err = _one_line(capsys.readouterr().err, "train")
    assert "accelerator='gpu'" in err


def test_a_corrupt_shard_is_one_line_naming_it(
    tmp_path: Path, smoke_args: list[str], smoke_cache_dir: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from superad.config import load_config
    from superad.scene_data.cache import ensure_cache, split_dir

    cfg = load_config("smoke", variant="bev", overrides=smoke_args[4:])
    ensure_cache(cfg, progress=False)
    data = tmp_path / "copy"
    shutil.copytree(smoke_cache_dir, data)
    shard = split_dir(load_config("smoke", variant="bev", overrides=[f"data.cache_dir={data}"]), "navtrain")
    shard = shard / "shard_00000.npz"
    shard.write_bytes(shard.read_bytes()[:1000])
    assert main(["train", *smoke_args, f"data.cache_dir={data}"]) == 2
    err = _one_line(capsys.readouterr().err, "train")
    assert f"{shard}: corrupt or truncated scene shard" in err


def test_help_does_not_import_torch() -> None:
    """``superad --help`` stays fast: building the parser loads no torch (4-5 s of imports)."""
    code = (
        "import sys; from superad.cli import build_parser; build_parser().format_help(); "
        "print('torch' in sys.modules)"
    )
    done = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, env=os.environ, check=True
    )
    assert done.stdout.strip() == "False"
