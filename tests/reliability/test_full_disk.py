"""A real full disk (a 3 MB tmpfs for the runs folder): one line naming the path, the run FAILED, every
checkpoint left on the disk loadable, no temporary file left behind."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from tests.reliability.resume_helpers import runs_by_status

#: Run inside the mount namespace after training: what is on the small disk, as JSON on stdout.
INSPECT = """
import json, sys
from pathlib import Path
from superad.checkpoints import CheckpointError, read_checkpoint
root = Path(sys.argv[1])
report = {"checkpoints": {}, "temporary": [str(p) for p in root.rglob("*.tmp")], "meta": {}}
for ckpt in root.rglob("*.ckpt"):
    try:
        read_checkpoint(ckpt)
        report["checkpoints"][ckpt.name] = "ok"
    except CheckpointError as err:
        report["checkpoints"][ckpt.name] = str(err)
for meta in root.rglob("meta.json"):
    report["meta"] = json.loads(meta.read_text())
print(json.dumps(report))
"""


@pytest.mark.slow
def test_a_full_disk_fails_the_run_in_one_line(tmp_path: Path, smoke_cache_dir: Path) -> None:
    if shutil.which("unshare") is None:
        pytest.skip("needs unshare(1) to mount a small tmpfs")
    small = tmp_path / "small"
    small.mkdir()
    probe = subprocess.run(["unshare", "-rm", "mount", "-t", "tmpfs", "-o", "size=3m", "tmpfs", str(small)],
                           capture_output=True, text=True)  # fmt: skip
    if probe.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs in a user namespace here: {probe.stderr.strip()}")
    store = tmp_path / "store"  # the MLflow store stays on the big disk: only run files fill up
    store.mkdir()
    args = [
        "--config", "smoke", "--variant", "bev", "trainer.max_epochs=3", "eval.splits=[navtest]",
        "eval.num_pictures=0", f"data.cache_dir={smoke_cache_dir}",
    ]  # fmt: skip
    script = (
        'mount -t tmpfs -o size=3m tmpfs "$0" && cd "$0" && '
        '"$1" -m superad.cli train "${@:2}" > train.out 2> train.err; echo "rc=$?" >&2; '
        'cat train.err >&2; "$1" -c "$INSPECT" "$0"'
    )
    env = {**os.environ, "SUPERAD_RUNS_DIR": str(small), "INSPECT": INSPECT,
           "MLFLOW_TRACKING_URI": f"sqlite:///{store / 'mlflow.db'}", "OMP_NUM_THREADS": "1"}  # fmt: skip
    done = subprocess.run(["unshare", "-rm", "bash", "-c", script, str(small), sys.executable, *args],
                          env=env, capture_output=True, text=True, timeout=600)  # fmt: skip
    err = done.stderr
    assert "rc=2" in err, err[-3000:]
    assert "Traceback" not in err, err[-3000:]
    last = err.rstrip("\n").splitlines()[-1]
    assert last.startswith("superad train: error: ") and str(small) in last, err[-2000:]
    assert "no space left on the device" in last and ".ckpt" in last
    report = json.loads(done.stdout.strip().splitlines()[-1])
    assert report["checkpoints"] and set(report["checkpoints"].values()) == {"ok"}, report
    assert report["temporary"] == []
    assert report["meta"]["status"] == "FAILED"
    assert runs_by_status(store) == {"FAILED": [report["meta"]["run_id"]]}
