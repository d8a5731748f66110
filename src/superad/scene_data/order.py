"""The order of navtrain samples: a pure function of (seed, epoch), resumable in the middle of an epoch.

torch's ``RandomSampler`` draws each epoch's permutation from a generator whose state is not in a
checkpoint, so a resumed run would see other batches than an uninterrupted one. ``EpochOrder`` derives
epoch ``e``'s permutation from ``(seed, e)`` alone (Lightning calls ``set_epoch`` before every epoch) and
can start the resumed epoch after the samples its completed batches already used.

Under DDP Lightning wraps the sampler in ``DistributedSamplerWrapper``, which deals ranks every
``world``-th index of this order; skipping ``batches x batch size x world`` indices then resumes each
rank at its own next batch.
"""

from __future__ import annotations

from collections.abc import Iterator

import torch
from torch.utils.data import Sampler


class EpochOrder(Sampler[int]):
    """Indices ``0..n-1`` in a seeded permutation per epoch; ``resume_at`` skips an epoch's used prefix."""

    def __init__(self, n: int, seed: int) -> None:
        if n < 1:
            raise ValueError(f"EpochOrder needs at least one sample, got n={n}")
        self.n = n
        self.seed = seed
        self.epoch = 0
        """Epoch whose permutation ``__iter__`` yields (set by Lightning through ``set_epoch``)."""
        self._skip: tuple[int, int] | None = None

    def set_epoch(self, epoch: int) -> None:
        """Yield epoch ``epoch``'s permutation next."""
        self.epoch = epoch

    def resume_at(self, epoch: int, samples_done: int) -> None:
        """Start epoch ``epoch`` after its first ``samples_done`` indices (once: later epochs are whole)."""
        if not 0 <= samples_done <= self.n:
            raise ValueError(f"resume_at: samples_done must be in [0, {self.n}], got {samples_done}")
        self._skip = (epoch, samples_done)

    def permutation(self, epoch: int) -> torch.Tensor:
        """int64 (n,): the order of epoch ``epoch``."""
        # A large odd multiplier keeps (seed, epoch) pairs from colliding for any realistic seed.
        generator = torch.Generator().manual_seed(self.seed * 1_000_003 + epoch)
        return torch.randperm(self.n, generator=generator)

    def __iter__(self) -> Iterator[int]:
        order = self.permutation(self.epoch)
        start = 0
        if self._skip is not None and self._skip[0] == self.epoch:
            start, self._skip = self._skip[1], None
        return iter(order[start:].tolist())

    def __len__(self) -> int:
        # The full length even when resuming: Lightning counts the resumed epoch's batches from the
        # completed ones it restored plus those still to come.
        return self.n
