"""Study definitions (``sweeps/*.yaml``): a typed, validated description of one Optuna study.

A study is either an ablation *grid* (every table row at every seed: the paper's Tables 3 and 4) or a
*tpe* search over config values (the lambda weights). The YAML names everything a run needs besides the
code: profile, seeds, evaluation splits, the table's rows and columns and the paper's numbers beside them.
``load_study_spec`` rejects unknown keys and bad values with the file and the dotted key in the message.
"""

from __future__ import annotations

import dataclasses
import itertools
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

from superad.config import ConfigError, known_profiles, known_variants
from superad.config.loading import read_yaml_mapping
from superad.sweeps.stats import BootstrapSpec, Claim, ClaimError, parse_claim
from superad_contracts import EVAL_SPLITS
from superad_contracts.dataclass_tree import from_tree
from superad_eval import DEFAULT_METRICS

#: Metric names the NAVSIM protocol reports per split (``<split>/<METRIC>`` in a training result): every
#: column of superad-eval's metric table, both protocols.
KNOWN_METRICS = DEFAULT_METRICS.all_columns()

_STUDY_NAME = re.compile(r"^[a-z0-9][a-z0-9_-]*$")


class SweepSpecError(ValueError):
    """A study YAML that does not fit the schema; the message names the file and the dotted key."""


@dataclass
class RowSpec:
    """One table row of an ablation grid: a config variant, trained at every seed of the study."""

    name: str
    """Row key, unique within the study (Optuna parameter value and MLflow tag ``superad.row``)."""
    label: str
    """The method's name as the paper's table prints it, e.g. ``Our BEV Enc (Seg Unc)``."""
    variant: str | None = None
    """Config variant (``configs/variants/<variant>.yaml``) trained for this row; None means ``name``."""
    paper: dict[str, float] = field(default_factory=dict)
    """The paper's numbers for this row (NAVSIM, percent), keyed by metric; shown beside ours, labelled."""
    overrides: tuple[str, ...] = ()
    """Dotted config overrides for this row only, applied after the study's ``overrides``."""

    @property
    def config_variant(self) -> str:
        """The variant name passed to ``load_config``."""
        return self.variant or self.name


@dataclass
class TableSpec:
    """The results table: which metrics are its columns and how our numbers are shown beside the paper's."""

    title: str
    """Heading of the table (Markdown, MLflow artifact and terminal report)."""
    columns: tuple[str, ...]
    """Metric names, in the paper's column order; each is read as ``<split>/<METRIC>`` from a trial."""
    labels: dict[str, str] = field(default_factory=dict)
    """Column header per metric where it differs from the metric name, e.g. ``{HC: "C (HC)"}``."""
    percent: bool = True
    """Our metrics are fractions in [0, 1]; show them times 100 to match the paper's percentages."""
    paper_source: str = ""
    """Where the paper's numbers come from (printed under the table, e.g. 'SUPER-AD Table 3, NAVSIM')."""
    chart: tuple[str, ...] = ("EPDMS", "DAC")
    """Metrics drawn in the bar-chart PNG, one panel each (rows on the x axis, one bar per split)."""
    digits: int = 2
    """Decimals printed for means, standard deviations and the paper's values."""

    def header(self, metric: str) -> str:
        """The column header of ``metric``."""
        return self.labels.get(metric, metric)


@dataclass
class ParamSpec:
    """One searched config value of a TPE study."""

    key: str
    """Dotted config key the sampled value is written to, e.g. ``loss.focal``."""
    low: float
    """Lower bound of the range (> 0 when ``log`` is true)."""
    high: float
    """Upper bound of the range (> low)."""
    log: bool = True
    """Sample log-uniformly (the loss weights span orders of magnitude)."""


@dataclass
class PrunerSpec:
    """Median pruning of TPE trials from their intermediate validation scores (``val/EPDMS`` per epoch)."""

    startup_trials: int = 3
    """Trials that always run to the end before any trial is pruned."""
    warmup_epochs: int = 1
    """Validation epochs a trial always gets before it can be pruned."""


@dataclass
class SearchSpec:
    """A TPE search: the variant trained, the budget, the objective and the searched ranges."""

    n_trials: int
    """Trials to finish (complete or pruned) in total, over all workers and resumes."""
    params: dict[str, ParamSpec]
    """Searched values: Optuna parameter name -> range and the config key it sets."""
    variant: str = "full"
    """Config variant every trial trains."""
    metric: str = "navval/EPDMS"
    """The objective: a key of the training result's metrics (``<split>/<METRIC>``)."""
    direction: Literal["maximize", "minimize"] = "maximize"
    """Optimisation direction of ``metric``."""
    prune_metric: str | None = "val/EPDMS"
    """Metric logged each validation epoch that the pruning callback watches; None turns pruning off."""
    pruner: PrunerSpec = field(default_factory=PrunerSpec)
    """Median-pruner settings."""
    sampler_seed: int = 0
    """Seed of the TPE sampler (the sequence of proposals is a function of it and the finished trials)."""


@dataclass
class ProfileSizes:
    """A study's sizes at one config profile: how many seeds, and the overrides that set the test-set
    sizes and the training budget (``data.splits.navhard=512``): the cpu study is powered, smoke fast."""

    seeds: tuple[int, ...] = ()
    """Training seeds at this profile; empty keeps the study's ``seeds``."""
    overrides: tuple[str, ...] = ()
    """Dotted config overrides at this profile, applied after the study's ``overrides``."""


@dataclass
class PowerSpec:
    """What the power estimate printed before a study assumes when no finished cells give a pilot.

    The defaults are measured on the cpu profile. navtest: issue 18's map-versus-confidence scoring with the
    same weights (SE of the paired mean x sqrt(n): 2.7 x sqrt(128)). navhard and navsafe: the largest
    per-unit SD of the paired differences between trained variants in `make ablation-unc` at c389b3e
    (docs/results/ablation-unc-cpu.md: navhard 19.5-25.3 per two-stage group, navsafe 32.6-34.9 per token;
    the map-versus-confidence pilot had given navsafe 23, too optimistic). Other splits take 34.
    """

    paired_sd: dict[str, float] = field(
        default_factory=lambda: {"navtest": 31.0, "navhard": 25.0, "navsafe": 35.0}
    )
    """Per-unit SD (points) of the paired difference between two rows, per split (a unit is a token, a
    two-stage group on navhard), used for every claimed metric until a pilot exists."""
    default_sd: float = 34.0
    """Per-unit paired SD (points) of a split missing from ``paired_sd``."""
    unit_share: float = 1.0
    """Share of the per-unit variance that is the unit's own (the same at every seed); the rest is seed x
    unit noise, which more seeds average out. 1.0 is the conservative choice: seeds do not help."""
    power: float = 0.8
    """Power at which the minimum detectable effect is quoted (the interval's level is the bootstrap's)."""


@dataclass
class StudySpec:
    """One study: an ablation grid (rows x seeds) or a TPE search, with its evaluation and its table."""

    study: str
    """Optuna study name and MLflow parent-run name, e.g. ``ablation-unc`` (lowercase, digits, - and _)."""
    kind: Literal["grid", "tpe"]
    """``grid``: every row at every seed (GridSampler); ``tpe``: a search over ``search.params``."""
    profile: str
    """Default config profile (``configs/<profile>.yaml``); ``superad sweep --profile`` overrides it."""
    seeds: tuple[int, ...]
    """Training seeds. A grid runs every row at each (2+ for mean and std); a search uses exactly one."""
    splits: tuple[str, ...]
    """Splits evaluated after training (``eval.splits``); the table shows each of them."""
    table: TableSpec
    """The results table."""
    description: str = ""
    """What the study reproduces (shown in MLflow as the parent run's description)."""
    overrides: tuple[str, ...] = ()
    """Dotted config overrides for every trial, e.g. ``trainer.threads=1``."""
    rows: tuple[RowSpec, ...] = ()
    """Grid rows in table order (grid studies only)."""
    search: SearchSpec | None = None
    """The search (tpe studies only)."""
    claims: tuple[str, ...] = ()
    """Claims of the paper the study checks (grid only), each ``<row> > <row> on [<split>] <METRIC>``;
    the results end with the paired difference, its interval and a verdict per claim and split."""
    inference_draws: int = 1
    """Inference-noise draws averaged per checkpoint and split (``eval.inference_draws`` of every cell)."""
    bootstrap: BootstrapSpec = field(default_factory=BootstrapSpec)
    """Replicates, level and seed of the paired bootstrap behind the intervals."""
    profiles: dict[str, ProfileSizes] = field(default_factory=dict)
    """Sizes per config profile (seeds, test-set sizes, training budget); a profile not listed runs the
    study's ``seeds`` and ``overrides`` as they are."""
    power: PowerSpec = field(default_factory=PowerSpec)
    """Assumptions of the power estimate printed before the study starts."""
    reuse: bool = True
    """Grid cells whose training identity equals a finished cell's (of any study) evaluate that cell's
    checkpoint instead of training (``superad.sweeps.reuse``); false trains every cell."""
    source: Path | None = None
    """The YAML file this spec was read from (set by the loader)."""

    def for_profile(self, profile: str | None) -> StudySpec:
        """This study at ``profile``: its ``profiles`` entry's seeds and overrides in effect (and removed)."""
        sizes = self.profiles.get(profile or "")
        if sizes is None:
            return dataclasses.replace(self, profiles={})
        return dataclasses.replace(
            self,
            seeds=sizes.seeds or self.seeds,
            overrides=(*self.overrides, *sizes.overrides),
            profiles={},
        )

    def row(self, name: str) -> RowSpec:
        """The row called ``name``."""
        for row in self.rows:
            if row.name == name:
                return row
        raise KeyError(f"study {self.study!r} has no row {name!r} (rows: {[r.name for r in self.rows]})")

    def parsed_claims(self) -> list[Claim]:
        """The ``claims`` parsed (validated when the spec was loaded)."""
        names = [r.name for r in self.rows]
        return [parse_claim(c, names, self.splits, self.table.columns) for c in self.claims]

    def grid(self) -> dict[str, list[Any]]:
        """The Optuna grid of a grid study: ``{"row": [...], "seed": [...]}``."""
        if self.kind != "grid":
            raise ValueError(f"study {self.study!r} is a {self.kind} study, it has no grid")
        return {"row": [r.name for r in self.rows], "seed": list(self.seeds)}

    def cells(self) -> list[dict[str, Any]]:
        """Every grid cell as Optuna parameters, rows in table order, seeds inner."""
        grid = self.grid()
        return [{"row": r, "seed": s} for r, s in itertools.product(grid["row"], grid["seed"])]


def _check(condition: bool, key: str, message: str) -> None:
    if not condition:
        raise SweepSpecError(f"'{key}': {message}")


def _check_metric(key: str, metric: str) -> None:
    _check(metric in KNOWN_METRICS, key, f"unknown metric {metric!r} (known: {', '.join(KNOWN_METRICS)})")


def _check_split_metric(key: str, value: str) -> None:
    split, sep, metric = value.partition("/")
    _check(bool(sep), key, f"{value!r} is not of the form <split>/<METRIC>, e.g. navval/EPDMS")
    _check(split in EVAL_SPLITS + ("val",), key, f"unknown split {split!r} in {value!r}")
    _check_metric(key, metric)


def validate_spec(spec: StudySpec) -> None:
    """Cross-field checks of a parsed spec; raises ``SweepSpecError`` naming the dotted key."""
    _check(
        bool(_STUDY_NAME.match(spec.study)),
        "study",
        f"{spec.study!r} must be lowercase letters, digits, - or _",
    )
    _check(
        spec.profile in known_profiles(), "profile", f"unknown profile {spec.profile!r} ({known_profiles()})"
    )
    _check(len(spec.splits) > 0, "splits", "name at least one split")
    for i, split in enumerate(spec.splits):
        _check(split in EVAL_SPLITS, f"splits.{i}", f"unknown split {split!r} (known: {list(EVAL_SPLITS)})")
    _check(len(set(spec.splits)) == len(spec.splits), "splits", f"repeated split in {list(spec.splits)}")
    _check(len(set(spec.seeds)) == len(spec.seeds), "seeds", f"repeated seed in {list(spec.seeds)}")
    for i, metric in enumerate(spec.table.columns):
        _check_metric(f"table.columns.{i}", metric)
    _check(len(spec.table.columns) > 0, "table.columns", "name at least one metric")
    for i, metric in enumerate(spec.table.chart):
        _check_metric(f"table.chart.{i}", metric)
    for metric in spec.table.labels:
        _check(metric in spec.table.columns, f"table.labels.{metric}", "labels a metric that is not a column")
    _check(0 <= spec.table.digits <= 6, "table.digits", f"must lie in 0..6, got {spec.table.digits}")
    _check(spec.inference_draws >= 1, "inference_draws", f"must be >= 1, got {spec.inference_draws}")
    for name, sizes in spec.profiles.items():
        _check(name in known_profiles(), f"profiles.{name}", f"unknown profile {name!r} ({known_profiles()})")
        _check(len(set(sizes.seeds)) == len(sizes.seeds), f"profiles.{name}.seeds", "repeated seed")
        if spec.kind == "grid" and sizes.seeds:
            _check(len(sizes.seeds) >= 2, f"profiles.{name}.seeds", "an ablation runs every row at 2+ seeds")
        if spec.kind == "tpe" and sizes.seeds:
            _check(len(sizes.seeds) == 1, f"profiles.{name}.seeds", "a search trains one seed per trial")
    for split, sd in spec.power.paired_sd.items():
        _check(split in EVAL_SPLITS, f"power.paired_sd.{split}", f"unknown split {split!r}")
        _check(sd > 0, f"power.paired_sd.{split}", f"must be > 0, got {sd}")
    _check(spec.power.default_sd > 0, "power.default_sd", f"must be > 0, got {spec.power.default_sd}")
    _check(
        0 <= spec.power.unit_share <= 1,
        "power.unit_share",
        f"must lie in [0, 1], got {spec.power.unit_share}",
    )
    _check(0.5 <= spec.power.power < 1, "power.power", f"must lie in [0.5, 1), got {spec.power.power}")
    if spec.kind == "grid":
        _validate_grid(spec)
    else:
        _validate_search(spec)


def _validate_grid(spec: StudySpec) -> None:
    _check(spec.search is None, "search", "only tpe studies have a search section")
    _check(len(spec.rows) > 0, "rows", "a grid study needs at least one row")
    _check(len(spec.seeds) >= 2, "seeds", f"an ablation runs every row at 2+ seeds, got {list(spec.seeds)}")
    names = [r.name for r in spec.rows]
    _check(len(set(names)) == len(names), "rows", f"repeated row name in {names}")
    variants = known_variants()
    for i, row in enumerate(spec.rows):
        _check(
            bool(_STUDY_NAME.match(row.name)),
            f"rows.{i}.name",
            f"{row.name!r} must be lowercase, digits, - or _",
        )
        _check(
            row.config_variant in variants,
            f"rows.{i}.variant",
            f"unknown variant {row.config_variant!r} ({variants})",
        )
        for metric in row.paper:
            _check(metric in spec.table.columns, f"rows.{i}.paper.{metric}", "is not one of table.columns")
    for i, text in enumerate(spec.claims):
        try:
            parse_claim(text, names, spec.splits, spec.table.columns)
        except ClaimError as err:
            raise SweepSpecError(f"'claims.{i}': {err}") from err


def _validate_search(spec: StudySpec) -> None:
    search = spec.search
    _check(search is not None, "search", "a tpe study needs a search section")
    assert search is not None
    _check(not spec.rows, "rows", "only grid studies have rows")
    _check(not spec.claims, "claims", "only grid studies check claims")
    _check(len(spec.seeds) == 1, "seeds", f"a search trains one seed per trial, got {list(spec.seeds)}")
    _check(search.n_trials > 0, "search.n_trials", f"must be > 0, got {search.n_trials}")
    _check(len(search.params) > 0, "search.params", "name at least one searched value")
    _check(search.variant in known_variants(), "search.variant", f"unknown variant {search.variant!r}")
    _check_split_metric("search.metric", search.metric)
    split = search.metric.partition("/")[0]
    _check(split in spec.splits, "search.metric", f"its split {split!r} is not in splits {list(spec.splits)}")
    if search.prune_metric is not None:
        _check_split_metric("search.prune_metric", search.prune_metric)
    _check(search.pruner.startup_trials >= 0, "search.pruner.startup_trials", "must be >= 0")
    _check(search.pruner.warmup_epochs >= 0, "search.pruner.warmup_epochs", "must be >= 0")
    for name, param in search.params.items():
        where = f"search.params.{name}"
        _check(bool(_STUDY_NAME.match(name)), where, "parameter names are lowercase letters, digits, - or _")
        _check(param.high > param.low, f"{where}.high", f"must exceed low ({param.low}), got {param.high}")
        _check(not param.log or param.low > 0, f"{where}.low", f"a log range needs low > 0, got {param.low}")
        _check(bool(param.key) and "=" not in param.key, f"{where}.key", f"{param.key!r} is not a dotted key")


def spec_from_mapping(tree: dict[str, Any], *, source: str = "<mapping>") -> StudySpec:
    """A validated spec from a YAML-shaped mapping; errors are ``SweepSpecError`` naming ``source``."""
    if "source" in tree:
        raise SweepSpecError(f"{source}: 'source': unknown key (it is set by the loader)")
    try:
        spec = from_tree(StudySpec, tree)
        validate_spec(spec)
    except (ConfigError, SweepSpecError) as err:
        raise SweepSpecError(f"{source}: {err}") from err
    except TypeError as err:
        # A missing required field surfaces as the dataclass constructor's TypeError.
        raise SweepSpecError(f"{source}: {err}") from err
    return spec


def load_study_spec(path: str | Path) -> StudySpec:
    """Read and validate a study YAML (``sweeps/ablation_unc.yaml``); errors name the file and the key."""
    path = Path(path)
    if not path.is_file():
        raise SweepSpecError(f"study file {str(path)!r} does not exist")
    try:
        tree = read_yaml_mapping(path)
    except ConfigError as err:
        raise SweepSpecError(str(err)) from err
    spec = spec_from_mapping(tree, source=str(path))
    spec.source = path.resolve()
    return spec
