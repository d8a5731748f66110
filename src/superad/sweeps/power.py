"""The power estimate a grid study prints before it starts: the expected SE of each claimed difference.

Model of one claim's paired differences d[s, u] (seed s of S, test unit u of U; points):
``d = delta + a_s + b_u + e_su`` with independent seed effects a (SD ``seed``), unit effects b shared by
every seed (SD ``unit``) and seed x unit noise e (SD ``residual``). The study's estimate is the mean of
d, whose standard error is

    SE = sqrt(seed**2 / S + unit**2 / U + residual**2 / (S * U)).

The paired bootstrap of ``superad.sweeps.stats`` resamples seeds and units independently; its variance is
V_a / S + V_b / U + V_e / (S U) with the sample's two-way components, so it estimates the same SE (a bit
above it, since the unit means carry residual / S). The minimum detectable effect is the true difference
that an interval at ``level`` excludes 0 for with probability ``power``: (z_{1-alpha/2} + z_power) x SE.

Without finished cells the components come from ``PowerSpec`` (issue 18's measured per-unit SDs; by
default all of it unit variance, so more seeds do not shrink the SE: conservative). When the study already
has finished cells of both rows of a claim (a resumed study), they are the pilot: a two-way ANOVA of
their paired differences (method of moments) gives the three components.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np
from scipy.stats import norm

from superad.sweeps.spec import PowerSpec


@dataclass(frozen=True)
class Components:
    """Standard deviations (points) of the parts of one paired difference, and where they come from."""

    seed: float
    """SD of a training seed's effect on the difference (the same for every unit)."""
    unit: float
    """SD of a test unit's effect (the same at every seed)."""
    residual: float
    """SD of the seed x unit remainder."""
    source: str
    """``assumed`` (``PowerSpec``) or ``pilot (S seeds x U units)``."""

    @property
    def per_unit_sd(self) -> float:
        """SD of one (seed, unit) difference."""
        return math.sqrt(self.seed**2 + self.unit**2 + self.residual**2)


def expected_se(c: Components, n_seeds: int, n_units: int) -> float:
    """SE of the mean paired difference over ``n_seeds`` seeds x ``n_units`` units (see the module)."""
    if n_seeds < 1 or n_units < 1:
        raise ValueError(f"need >= 1 seed and unit, got {n_seeds} seeds and {n_units} units")
    return math.sqrt(c.seed**2 / n_seeds + c.unit**2 / n_units + c.residual**2 / (n_seeds * n_units))


def z_factor(level: float, power: float) -> float:
    """z_{1-alpha/2} + z_power: the MDE in SEs for a two-sided interval at ``level``."""
    return float(norm.ppf(0.5 + level / 2) + norm.ppf(power))


def assumed(spec: PowerSpec, split: str) -> Components:
    """The components ``PowerSpec`` assumes on ``split``."""
    sd = spec.paired_sd.get(split, spec.default_sd)
    return Components(
        seed=0.0,
        unit=sd * math.sqrt(spec.unit_share),
        residual=sd * math.sqrt(1.0 - spec.unit_share),
        source="assumed",
    )


def pilot(diff: np.ndarray) -> Components:
    """Components estimated from a pilot's paired differences (S seeds, U units), NaN-free.

    Two-way ANOVA without replication: MS_e estimates residual**2, (MS_s - MS_e) / U the seed variance and
    (MS_u - MS_e) / S the unit variance (negative estimates clip to 0). With one seed the seed and
    residual parts cannot be told apart from the unit part: all of the variance counts as unit variance.
    """
    s, u = diff.shape
    if u < 2:
        raise ValueError(f"a pilot needs >= 2 units, got {u}")
    if s == 1:
        return Components(0.0, float(diff.std(ddof=1)), 0.0, f"pilot (1 seed x {u} units)")
    grand = diff.mean()
    seed_means, unit_means = diff.mean(axis=1), diff.mean(axis=0)
    ms_s = u * ((seed_means - grand) ** 2).sum() / (s - 1)
    ms_u = s * ((unit_means - grand) ** 2).sum() / (u - 1)
    resid = diff - seed_means[:, None] - unit_means[None, :] + grand
    ms_e = (resid**2).sum() / ((s - 1) * (u - 1))
    return Components(
        seed=math.sqrt(max(0.0, (ms_s - ms_e) / u)),
        unit=math.sqrt(max(0.0, (ms_u - ms_e) / s)),
        residual=math.sqrt(ms_e),
        source=f"pilot ({s} seeds x {u} units)",
    )


@dataclass(frozen=True)
class PowerLine:
    """The estimate for one claim on one split."""

    claim: str
    """The claim as the study names it."""
    split: str
    """Split it is checked on."""
    n_seeds: int
    """Seeds the study trains."""
    n_units: int
    """Test units of the split at the configured size (tokens; two-stage groups on navhard)."""
    components: Components
    """Assumed or pilot variance components."""
    se: float
    """Expected SE of the paired difference (points)."""
    half_width: float
    """Expected half-width of the interval (z_{1-alpha/2} x SE)."""
    mde: float
    """Minimum detectable effect at the interval's level and ``PowerSpec.power``."""


def power_lines(
    claims: Sequence[tuple[str, str]],
    n_seeds: int,
    n_units: Mapping[str, int],
    spec: PowerSpec,
    level: float,
    pilots: Mapping[tuple[str, str], Components] | None = None,
) -> list[PowerLine]:
    """One line per (claim text, split): pilots where given, else ``spec``'s assumptions."""
    lines = []
    for claim, split in claims:
        comp = (pilots or {}).get((claim, split)) or assumed(spec, split)
        se = expected_se(comp, n_seeds, n_units[split])
        lines.append(
            PowerLine(
                claim,
                split,
                n_seeds,
                n_units[split],
                comp,
                se,
                z_factor(level, 0.5) * se,
                z_factor(level, spec.power) * se,
            )  # fmt: skip
        )
    return lines


def render_power(lines: Sequence[PowerLine], level: float, power: float, title: str) -> str:
    """The printed estimate: a Markdown table, one line per claim and split."""
    pct = f"{100 * level:g} %"
    out = [
        f"{title}: expected SE of each claimed difference (points) at {lines[0].n_seeds if lines else 0} "
        f"seeds; a {pct} interval excludes 0 for a true difference of MDE with probability "
        f"{100 * power:g} %.",
        "",
        f"| claim | split | units | SD per unit | source | SE | {pct} half-width | MDE |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for line in lines:
        out.append(
            f"| {line.claim} | {line.split} | {line.n_units} | {line.components.per_unit_sd:.1f} | "
            f"{line.components.source} | {line.se:.2f} | {line.half_width:.2f} | {line.mde:.2f} |"
        )
    return "\n".join(out)
