"""Checkpoint files: written atomically in their own folder, read back with a one-line error when bad.

Lightning's own writer stages a checkpoint in the system temp folder and moves it across filesystems,
so a full disk or a kill can leave ``last.ckpt`` truncated; ``AtomicCheckpointIO`` writes through
``superad_contracts.atomic.atomic_write`` instead. ``read_checkpoint`` loads with torch's ``weights_only``
unpickler only and turns every way a file can be wrong (missing, a folder, truncated, not a torch
checkpoint, not ours) into a ``CheckpointError`` naming the file, never suggesting to unpickle it.
"""

from __future__ import annotations

import os
import pickle
import zipfile
from pathlib import Path
from typing import Any

import torch
from lightning.fabric.plugins.io.torch_io import TorchCheckpointIO

from superad_contracts.atomic import atomic_write

#: Keys every checkpoint that ``superad train`` writes holds (Lightning's, plus our hyperparameters).
REQUIRED_KEYS = ("state_dict", "hyper_parameters")


class CheckpointError(ValueError):
    """A checkpoint file that cannot be used; the message names the file and what is wrong with it."""


class AtomicCheckpointIO(TorchCheckpointIO):
    """Lightning checkpoint IO that writes ``path`` via a temporary file in ``path``'s own folder."""

    def save_checkpoint(self, checkpoint: dict[str, Any], path: Any, storage_options: Any = None) -> None:
        """Serialise ``checkpoint`` and replace ``path`` atomically (the folder is created if missing)."""
        if storage_options is not None:
            raise TypeError(f"{type(self).__name__} takes no storage_options, got {storage_options!r}")
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        with atomic_write(path) as handle:
            torch.save(checkpoint, handle)


def read_checkpoint(path: str | Path, map_location: str | torch.device = "cpu") -> dict[str, Any]:
    """The contents of a checkpoint written by ``superad train``; ``CheckpointError`` when unusable."""
    path = Path(path)
    if not path.exists():
        raise FileNotFoundError(f"checkpoint {path} does not exist")
    if path.is_dir():
        raise CheckpointError(f"checkpoint {path} is a directory; pass the .ckpt file inside it")
    if os.path.getsize(path) == 0:
        raise CheckpointError(f"checkpoint {path} is empty (0 bytes)")
    # torch checkpoints are zip archives; a truncated one has lost its central directory at the end.
    if not zipfile.is_zipfile(path):
        raise CheckpointError(
            f"checkpoint {path} is truncated or not a torch checkpoint (no zip central directory)"
        )
    try:
        content = torch.load(path, map_location=map_location, weights_only=True)
    except pickle.UnpicklingError:
        # torch's message here advises weights_only=False, i.e. running the file's code: never relay it.
        raise CheckpointError(
            f"checkpoint {path} is not a superad checkpoint: it holds pickled Python objects, which are "
            "not loaded because unpickling can run arbitrary code"
        ) from None
    except (RuntimeError, OSError, EOFError, zipfile.BadZipFile) as err:
        raise CheckpointError(f"checkpoint {path} is corrupt or truncated ({type(err).__name__})") from None
    if not isinstance(content, dict) or any(k not in content for k in REQUIRED_KEYS):
        raise CheckpointError(
            f"checkpoint {path} is not a superad checkpoint (needs keys {list(REQUIRED_KEYS)})"
        )
    if "config" not in content["hyper_parameters"]:
        raise CheckpointError(f"checkpoint {path} is not a superad checkpoint (no hyper_parameters.config)")
    return content
