"""Exact resume under DDP: 2 CPU processes (gloo) killed after a mid-epoch checkpoint resume to the
metric history of an uninterrupted DDP run, step for step; each rank's share of navtrain's order is
the shard Lightning dealt and continues where the rank stood."""

from __future__ import annotations

import os
import signal
import subprocess
import time
from pathlib import Path

import pytest
import torch
from lightning.fabric.utilities.distributed import DistributedSamplerWrapper

from superad.scene_data.order import EpochOrder
from tests.reliability.resume_helpers import histories, runs_by_status, store_env, train, train_command

#: 3 epochs of 2 steps per rank (navtrain 32 scenes, batch 8, 2 ranks), a resume checkpoint every step.
DDP_ARGS = [
    "--config", "smoke", "--variant", "bev", "--devices", "2", "--strategy", "ddp", "trainer.max_epochs=3",
    "trainer.checkpoint_every_n_steps=1", "eval.splits=[navtest]", "eval.num_pictures=0",
]  # fmt: skip
#: The kill comes once ``last.ckpt`` holds this step: epoch 1 after its first batch (or, when the run got
#: ahead of the signal, epoch 2 after its first), so the resumed epoch starts in its middle (each rank
#: skips the batches it had done).
KILL_AT_STEP = 3


@pytest.mark.parametrize(("n", "world"), [(16, 2), (15, 2), (7, 3)])
def test_each_rank_gets_the_shard_lightning_dealt(n: int, world: int) -> None:
    """The reference: Lightning's DistributedSamplerWrapper around the one-process order, which dealt
    the shards before EpochOrder dealt them itself."""
    for epoch in (0, 3):
        whole = EpochOrder(n, seed=5)
        shares = []
        for rank in range(world):
            lightning = DistributedSamplerWrapper(
                EpochOrder(n, seed=5), num_replicas=world, rank=rank, shuffle=False
            )
            lightning.set_epoch(epoch)
            order = EpochOrder(n, seed=5, rank=rank, world=world)
            order.set_epoch(epoch)
            shares.append(list(order))
            assert shares[-1] == list(lightning) and len(order) == len(lightning)
        # Together the shards hold the epoch's permutation (padded with its first indices).
        assert sorted(set().union(*shares)) == sorted(whole.permutation(epoch).tolist())


def test_a_resumed_rank_continues_its_own_share() -> None:
    full = EpochOrder(16, seed=5, rank=1, world=2)
    full.set_epoch(2)
    share = list(full)
    resumed = EpochOrder(16, seed=5, rank=1, world=2)
    resumed.resume_at(2, 4)
    resumed.set_epoch(2)
    assert list(resumed) == share[4:]
    resumed.set_epoch(3)
    full.set_epoch(3)
    assert list(resumed) == list(full)  # only the resumed epoch is cut
    with pytest.raises(ValueError, match=r"samples_done must be in \[0, 8\]"):
        resumed.resume_at(2, 9)


def _wait_for_step(runs: Path, proc: subprocess.Popen, step: int, timeout: float) -> None:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        for last in runs.glob("train/*/checkpoints/last.ckpt"):
            # Written atomically (a temporary file renamed over it), so a read never sees half a file.
            if torch.load(last, map_location="cpu", weights_only=True)["global_step"] >= step:
                return
        if proc.poll() is not None:
            raise AssertionError(f"training exited ({proc.returncode}) before step {step}'s checkpoint")
        time.sleep(0.05)
    raise AssertionError(f"no checkpoint of step {step} within {timeout} s")


def _killed_mid_epoch(args: list[str], root: Path, attempts: int = 3) -> Path:
    """The runs folder of a DDP training killed by SIGKILL right after a mid-epoch checkpoint.

    The kill follows the poll that sees step KILL_AT_STEP's checkpoint, and on a loaded machine the run
    can write a step or two more before the signal lands. Any checkpoint inside an epoch is what the
    test needs (odd steps: 2 steps per epoch); one on an epoch boundary or at the end is retried in a
    fresh folder."""
    seen = []
    for attempt in range(attempts):
        killed = root / f"killed-{attempt}"
        # Its own session, so that one signal reaches rank 0 and the rank-1 process it launched.
        proc = subprocess.Popen(
            train_command(*args), env=store_env(killed), stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
            start_new_session=True,
        )  # fmt: skip
        try:
            _wait_for_step(killed, proc, KILL_AT_STEP, timeout=600)
            os.killpg(proc.pid, signal.SIGKILL)  # as a preempted node: no handler runs on either rank
            proc.wait(timeout=60)
        finally:
            if proc.poll() is None:
                os.killpg(proc.pid, signal.SIGKILL)
                proc.wait(timeout=60)
        (last,) = killed.glob("train/*/checkpoints/last.ckpt")
        content = torch.load(last, map_location="cpu", weights_only=True)
        step = content["global_step"]
        seen.append(step)
        if step % 2 == 1 and KILL_AT_STEP <= step < 6:
            assert content["callbacks"]["ResumeCheckpoint"]["batches_done"] == 1  # inside its epoch
            return killed
    raise AssertionError(f"no kill landed inside an epoch in {attempts} attempts (checkpoints at {seen})")


@pytest.mark.slow
def test_a_killed_ddp_run_resumes_to_the_uninterrupted_run(tmp_path: Path, smoke_cache_dir: Path) -> None:
    args = [*DDP_ARGS, f"data.cache_dir={smoke_cache_dir}"]
    reference = tmp_path / "uninterrupted"
    done = train(args, reference, timeout=900)
    assert done.returncode == 0, done.stdout[-2000:] + done.stderr[-3000:]
    (ref_id,) = runs_by_status(reference)["FINISHED"]
    expected = histories(reference, ref_id)
    assert {step for step, _ in expected["train/loss_step"]} == set(range(6))  # 3 epochs x 2 steps

    killed = _killed_mid_epoch(args, tmp_path)
    resumed = train([*args, "--resume"], killed, timeout=900)
    assert resumed.returncode == 0, resumed.stdout[-2000:] + resumed.stderr[-3000:]
    (run_id,) = runs_by_status(killed)["FINISHED"]
    assert runs_by_status(killed) == {"FINISHED": [run_id]}
    assert histories(killed, run_id) == expected
