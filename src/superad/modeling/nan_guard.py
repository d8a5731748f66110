"""Stop training on the first non-finite loss term, naming the term."""

from __future__ import annotations

from collections.abc import Mapping

import torch


class NonFiniteLossError(FloatingPointError):
    """A loss term became NaN or infinite; the message names the term and the step."""


def first_non_finite(terms: Mapping[str, torch.Tensor]) -> str | None:
    """Name of the first term (in order) whose value is NaN or +-inf, or None when all are finite."""
    for name, value in terms.items():
        if not bool(torch.isfinite(value.detach()).all()):
            return name
    return None


def check_finite(terms: Mapping[str, torch.Tensor], *, step: int) -> None:
    """Raise ``NonFiniteLossError`` naming the first non-finite term of ``terms`` at optimiser ``step``."""
    name = first_non_finite(terms)
    if name is not None:
        value = float(terms[name].detach().float().mean())
        raise NonFiniteLossError(
            f"loss term '{name}' is {value} at step {step}; training stopped "
            f"(finite terms: {[k for k in terms if k != name and bool(torch.isfinite(terms[k]).all())]})"
        )
