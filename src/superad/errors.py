"""How the ``superad`` command reports a failure: one line on stderr, the traceback only on request.

``describe`` turns an exception into that line and an exit status: 2 for what a user can cause and fix
(a bad config, file, folder, disk, tracking URI or accelerator: config and value errors and every
``OSError``), 1 for anything else (a bug: the line
says so and how to see the traceback). ``--debug`` or ``SUPERAD_DEBUG=1`` re-raises instead, so the
full traceback is printed. Nothing here imports torch, so this module is cheap to load.
"""

from __future__ import annotations

import errno
import os
import sys

#: Set to 1 to print tracebacks instead of one-line errors (same as ``--debug``).
DEBUG_ENV = "SUPERAD_DEBUG"
#: Appended to every one-line error.
DEBUG_HINT = f"(--debug or {DEBUG_ENV}=1 shows the traceback)"

#: errno -> what it means for a path, and what to do about it.
_OS_ADVICE = {
    errno.ENOSPC: (
        "no space left on the device",
        "free space there or point SUPERAD_RUNS_DIR / SUPERAD_DATA_DIR at a larger disk",
    ),
    errno.EDQUOT: ("disk quota exceeded", "free space or raise the quota"),
    errno.EROFS: ("read-only file system", "point SUPERAD_RUNS_DIR / SUPERAD_DATA_DIR at a writable folder"),
    errno.EACCES: ("permission denied", "check the folder's permissions"),
    errno.EPERM: ("operation not permitted", "check the folder's permissions"),
    errno.ENOENT: ("no such file or directory", "check the path"),
    errno.ENOTDIR: ("a part of the path is not a directory", "check the path"),
    errno.EISDIR: ("is a directory", "pass a file"),
}


def debug_requested(flag: bool = False) -> bool:
    """Whether tracebacks were asked for, by ``--debug`` or ``SUPERAD_DEBUG=1``."""
    return flag or os.environ.get(DEBUG_ENV, "") not in ("", "0")


#: (module, class) of the project's own user-error types.
_USER_ERRORS = (
    ("superad_contracts.dataclass_tree", "ConfigError"),
    ("superad.checkpoints", "CheckpointError"),
    ("superad.tracking.server", "TrackingServerError"),
)


def _user_error_types() -> tuple[type[BaseException], ...]:
    # Only the loaded modules are asked: an error can only have been raised by a module that is loaded,
    # and importing superad.checkpoints to test a config error would load torch (seconds) for nothing.
    loaded = (sys.modules.get(module) for module, _ in _USER_ERRORS)
    ours = tuple(getattr(mod, name) for mod, (_, name) in zip(loaded, _USER_ERRORS) if mod is not None)
    return (*ours, ValueError, LookupError)


def describe(err: BaseException) -> tuple[str, int]:
    """(one-line message, exit status) for an exception that ended a command."""
    if isinstance(err, KeyboardInterrupt):
        return "interrupted", 130
    if isinstance(err, OSError) and err.filename and err.errno in _OS_ADVICE:
        what, fix = _OS_ADVICE[err.errno]
        return f"{err.filename}: {what}; {fix}", 2
    if isinstance(err, OSError) and err.filename:
        return f"{err.filename}: {err.strerror or err}", 2
    if isinstance(err, OSError):
        # Our own FileNotFoundError / ConnectionError messages already name the path or URI.
        return " ".join(str(err).split()) or type(err).__name__, 2
    if isinstance(err, _user_error_types()):
        return " ".join(str(err).split()) or type(err).__name__, 2
    text = " ".join(str(err).split())
    return f"internal error {type(err).__name__}: {text} {DEBUG_HINT}", 1
