"""The order of navtrain samples: a pure function of (seed, epoch), resumable in the middle of an epoch.

torch's ``RandomSampler`` draws each epoch's permutation from a generator whose state is not in a
checkpoint, so a resumed run would see other batches than an uninterrupted one. ``EpochOrder`` derives
epoch ``e``'s permutation from ``(seed, e)`` alone (Lightning calls ``set_epoch`` before every epoch) and
can start the resumed epoch after the samples its completed batches already used.

Under DDP each rank takes every ``world``-th index of the permutation (padded to a multiple of
``world`` with its first indices), the shards Lightning's ``DistributedSamplerWrapper`` deals. The
order shards itself instead of leaving that to the wrapper, because the wrapper indexes the sampler's
output by the positions of the whole epoch: after a mid-epoch resume the sampler yields fewer indices
and the wrapper failed with ``IndexError: list index out of range`` (tests/reliability/test_ddp_resume.py).
It is a ``DistributedSampler`` so that Lightning does not wrap it.
"""

from __future__ import annotations

import math
from collections.abc import Iterator

import torch
from torch.utils.data import DistributedSampler


class EpochOrder(DistributedSampler):
    """This rank's share of indices ``0..n-1`` in a seeded permutation per epoch; ``resume_at`` skips the
    part of an epoch's share that completed batches used."""

    def __init__(self, n: int, seed: int, rank: int = 0, world: int = 1) -> None:
        if n < 1:
            raise ValueError(f"EpochOrder needs at least one sample, got n={n}")
        if not 0 <= rank < world:
            raise ValueError(f"EpochOrder: rank must be in [0, {world}), got rank={rank} of world={world}")
        # The base only records the sizes; __iter__ below deals the shards. range(n) stands for the dataset.
        super().__init__(range(n), num_replicas=world, rank=rank, shuffle=False, seed=seed)
        self.n = n
        self.world = world
        self.share = math.ceil(n / world)
        """Indices per rank and epoch (the permutation is padded to ``share x world``)."""
        self.epoch = 0
        """Epoch whose permutation ``__iter__`` deals (set by Lightning through ``set_epoch``)."""
        self._skip: tuple[int, int] | None = None

    def set_epoch(self, epoch: int) -> None:
        """Deal epoch ``epoch``'s permutation next."""
        self.epoch = epoch

    def resume_at(self, epoch: int, samples_done: int) -> None:
        """Start epoch ``epoch`` after the first ``samples_done`` indices of this rank's share (once:
        later epochs are whole)."""
        if not 0 <= samples_done <= self.share:
            raise ValueError(f"resume_at: samples_done must be in [0, {self.share}], got {samples_done}")
        self._skip = (epoch, samples_done)

    def permutation(self, epoch: int) -> torch.Tensor:
        """int64 (n,): the order of epoch ``epoch`` (over all ranks)."""
        # A large odd multiplier keeps (seed, epoch) pairs from colliding for any realistic seed.
        generator = torch.Generator().manual_seed(self.seed * 1_000_003 + epoch)
        return torch.randperm(self.n, generator=generator)

    def __iter__(self) -> Iterator[int]:
        order = self.permutation(self.epoch).tolist()
        # Padding as DistributedSampler pads (repeat the first indices), so that one process (world 1)
        # yields the permutation itself and DDP ranks get the shards Lightning's wrapper dealt before.
        padded = (order * math.ceil(self.share * self.world / self.n))[: self.share * self.world]
        share = padded[self.rank :: self.world]
        start = 0
        if self._skip is not None and self._skip[0] == self.epoch:
            start, self._skip = self._skip[1], None
        return iter(share[start:])

    def __len__(self) -> int:
        # The full share even when resuming: Lightning counts the resumed epoch's batches from the
        # completed ones it restored plus those still to come.
        return self.share
