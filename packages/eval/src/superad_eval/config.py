"""NAVSIM scorer, simulator and vehicle constants as typed configs (epdms-spec.md §4, §9, §12)."""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from enum import StrEnum
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from superad_eval.metric_set import MetricSet


def _as_mode(value: object, name: str) -> EvalMode:
    try:
        return EvalMode(value)
    except ValueError as exc:
        raise ValueError(f"{name} is {value!r}, not one of {[m.value for m in EvalMode]}") from exc


class Protocol(StrEnum):
    """Which NAVSIM score to compute."""

    EPDMS = "epdms"
    """v2 (NAVSIM main): NC DAC DDC TLC multipliers; EP TTC LK HC EC weighted 5 5 2 2 2."""
    PDMS = "pdms"
    """v1 (branch v1.1): NC DAC multipliers; EP TTC C weighted 5 5 2 (DDC reported, weight 0)."""


class Traffic(StrEnum):
    """How the other vehicles move while a plan is scored (NAVSIM's traffic agents policy)."""

    AUTO = "auto"
    """NAVSIM v2's choice per evaluation: REACTIVE for a two-stage (navhard) EPDMS evaluation, LOG_REPLAY
    for one-stage and v1 PDMS (`ScorerConfig.resolve_traffic`); a lone `SceneEvaluator` uses log replay."""
    REACTIVE = "reactive"
    """Vehicles become IDM agents on the lane graph that react to the simulated ego
    (`superad_eval.idm_traffic`); pedestrians, bicycles and static objects stay log replay. EPDMS only."""
    LOG_REPLAY = "log-replay"
    """Every object replays its logged track (NAVSIM `non_reactive`)."""


class EvalMode(StrEnum):
    """Which code path a quirk follows: NAVSIM's official one or the mathematically intended one."""

    NAVSIM = "navsim"
    """Reproduce NAVSIM's official scorer (commit 0a380a9) where it departs from its own documentation:
    the velocity fit's banded matrix as it is actually built, nuPlan's unclipped relative-angle arccos,
    PDM-Closed's implementation details. The default, so scores compare with the leaderboard."""
    SPEC = "spec"
    """The behaviour the spec / nuPlan docstrings describe: a jerk penalty on true first differences of
    acceleration, a clipped arccos, the spec's PDM-Closed (see the package README)."""


@dataclass(frozen=True)
class VehicleParameters:
    """Ego vehicle geometry (nuPlan `get_pacifica_parameters`)."""

    half_width: float = 1.1485
    """Half the body width, m."""
    front_length: float = 4.049
    """Rear axle to front bumper, m."""
    rear_length: float = 1.127
    """Rear axle to rear bumper, m."""
    wheel_base: float = 3.089
    """Rear axle to front axle, m."""

    @property
    def half_length(self) -> float:
        """Half the body length, m (2.588)."""
        return (self.front_length + self.rear_length) / 2.0

    @property
    def rear_axle_to_center(self) -> float:
        """Rear axle to box centre along the heading, m (1.461)."""
        return self.half_length - self.rear_length


@dataclass(frozen=True)
class SimulatorConfig:
    """LQR tracker and kinematic bicycle constants (nuPlan BatchLQRTracker / BatchKinematicBicycleModel)."""

    dt: float = 0.1
    """Simulation step, s (NAVSIM overwrites the tracker's discretisation with the proposal interval)."""
    num_steps: int = 40
    """Steps simulated; states = num_steps + 1 (t = 0 .. 4 s)."""
    tracking_horizon: int = 10
    """LQR look-ahead in steps."""
    jerk_penalty: float = 1e-4
    """Velocity-profile fit: penalty on first differences of the acceleration."""
    curvature_rate_penalty: float = 1e-2
    """Curvature-profile fit: ridge penalty on the curvature rate."""
    initial_curvature_penalty: float = 1e-10
    """Curvature-profile fit: ridge penalty on the initial curvature."""
    q_longitudinal: float = 10.0
    """Longitudinal LQR state weight."""
    r_longitudinal: float = 1.0
    """Longitudinal LQR input weight."""
    q_lateral: tuple[float, float, float] = (1.0, 10.0, 0.0)
    """Lateral LQR weights on (lateral error, heading error, steering angle)."""
    r_lateral: float = 1.0
    """Lateral LQR input (steering rate) weight."""
    stopping_velocity: float = 0.2
    """Below this reference and current speed (m/s) the proportional stopping controller takes over."""
    stopping_gain: float = 0.5
    """Proportional gain of the stopping controller, 1/s."""
    accel_time_constant: float = 0.2
    """First-order lag of the acceleration command, s."""
    steering_time_constant: float = 0.05
    """First-order lag of the steering command, s."""
    max_steering_angle: float = 1.0471975511965976
    """Steering angle limit, rad (pi / 3)."""
    mode: EvalMode = EvalMode.NAVSIM
    """Velocity-fit regulariser. NAVSIM: `_make_banded_difference_matrix` as it runs (its -1 band
    overwrites the +1 band, so every acceleration but the last pair is ridge-penalised); SPEC: first
    differences of acceleration."""

    def __post_init__(self) -> None:
        object.__setattr__(self, "mode", _as_mode(self.mode, "SimulatorConfig.mode"))


@dataclass(frozen=True)
class ReactiveTrafficConfig:
    """Constants of the reactive IDM traffic agents (NAVSIM `navsim_IDM_traffic_agents.yaml`)."""

    target_velocity: float = 10.0
    """Desired free-road speed, m/s, for an agent whose lane has no speed limit."""
    min_gap: float = 1.0
    """IDM minimum gap to the leader, m (also the lower clamp of the gap)."""
    headway_time: float = 1.5
    """IDM desired time headway, s; it also stretches each agent's occupancy ahead by speed * headway."""
    accel_max: float = 1.0
    """IDM maximum acceleration, m/s^2 (the Euler step clips the IDM acceleration to it)."""
    decel_max: float = 2.0
    """IDM comfortable deceleration, m/s^2 (the Euler step clips the IDM deceleration to it)."""
    acceleration_exponent: float = 4.0
    """IDM free-road exponent (nuPlan hard-codes 4)."""
    minimum_path_length: float = 20.0
    """Route extension (spec mode): successors are appended while less than this plus target speed *
    headway of path is left, m."""
    radius: float = 100.0
    """Agents whose box centre is farther than this from the ego box centre are dropped for good, m."""
    snap_threshold: float = 3.0
    """A vehicle farther than this from its lane centerline is not made an IDM agent, m."""
    parked_speed: float = 0.1
    """An un-snapped vehicle slower than this (m/s) and outside every lane and intersection is kept
    standing at its t = 0 box (NAVSIM `add_open_loop_parked_vehicles`)."""
    add_parked_vehicles: bool = True
    """Keep un-snapped parked / off-centerline vehicles at their t = 0 box (else they vanish after t = 0)."""
    dt: float = 0.1
    """Propagation step, s (NAVSIM's fixed `tspan`)."""


def _default_metric_set() -> MetricSet:
    # Imported on use: the metric table binds the metric functions, and those take a ScorerConfig.
    from superad_eval.metric_set import DEFAULT_METRICS

    return DEFAULT_METRICS


@dataclass(frozen=True)
class ScorerConfig:
    """`PDMScorerConfig` defaults plus the hard-coded thresholds of NAVSIM's scorer (the metric weights are
    rows of `metric_set`)."""

    driving_direction_horizon: float = 1.0
    """DDC window, s (divided by dt: 10 steps, summing 11 entries)."""
    driving_direction_compliance_threshold: float = 2.0
    """DDC: oncoming distance below this (m) gives 1."""
    driving_direction_violation_threshold: float = 6.0
    """DDC: below this (m) gives 0.5, else 0."""
    stopped_speed_threshold: float = 5e-3
    """TTC: no violation while the ego is slower than this, m/s."""
    future_collision_horizon_window: float = 1.0
    """TTC projection window, s (times a hard-coded 10: offsets 0, 3, 6, 9 steps)."""
    ttc_step_stride: int = 3
    """TTC projection stride in steps."""
    progress_distance_threshold: float = 5.0
    """EP: normalise only if the best masked progress exceeds this, m."""
    lane_keeping_deviation_limit: float = 0.5
    """LK lateral limit, m."""
    lane_keeping_horizon_window: float = 2.0
    """LK: this many seconds (20 steps) consecutively beyond the limit give LK 0."""
    collision_stopped_speed: float = 0.05
    """NC: ego / track speed at or below which it counts as stopped, m/s."""
    ahead_angle_deg: float = 30.0
    """`is_agent_ahead`: relative angle below this, degrees."""
    behind_angle_deg: float = 150.0
    """`is_agent_behind`: relative angle above this, degrees."""
    map_radius: float = 100.0
    """Map polygons farther than this from the ego (m) are dropped, as PDMDrivableMap does."""
    ec_sigma_squared: float = 0.1
    """Two-stage Gaussian stage-2 weight variance, m^2."""
    vehicle: VehicleParameters = field(default_factory=VehicleParameters)
    """Ego geometry."""
    simulator: SimulatorConfig = field(default_factory=SimulatorConfig)
    """Tracker and motion model."""
    mode: EvalMode = EvalMode.NAVSIM
    """Scorer and PDM-Closed code path: NAVSIM (nuPlan's unclipped relative-angle arccos, NAVSIM's
    PDM-Closed details) or SPEC. The velocity fit follows `simulator.mode`; `for_mode` sets both."""
    metric_set: MetricSet = field(default_factory=_default_metric_set)
    """The metrics scored, their roles and weights (`superad_eval.metric_set.DEFAULT_METRICS`: NAVSIM's)."""
    traffic: Traffic = field(default=Traffic.AUTO, metadata={"reference_key": False})
    """How other vehicles move while a plan is scored: AUTO (NAVSIM v2: reactive for two-stage EPDMS, log
    replay otherwise), REACTIVE or LOG_REPLAY. PDM-Closed's reference does not depend on it."""
    reactive: ReactiveTrafficConfig = field(
        default_factory=ReactiveTrafficConfig, metadata={"reference_key": False}
    )
    """IDM constants of the reactive traffic agents (used when `traffic` resolves to REACTIVE)."""

    def __post_init__(self) -> None:
        object.__setattr__(self, "mode", _as_mode(self.mode, "ScorerConfig.mode"))
        try:
            object.__setattr__(self, "traffic", Traffic(self.traffic))
        except ValueError as exc:
            raise ValueError(
                f"ScorerConfig.traffic is {self.traffic!r}, not one of {[t.value for t in Traffic]}"
            ) from exc

    def resolve_traffic(self, protocol: Protocol | str, two_stage: bool) -> ScorerConfig:
        """This config with `traffic` AUTO replaced by NAVSIM v2's choice for the evaluation (REACTIVE for
        a two-stage EPDMS evaluation, else LOG_REPLAY); REACTIVE with PDMS raises ValueError (NAVSIM v1
        has no reactive agents, and v1's TTC looks past the simulated horizon)."""
        protocol = Protocol(protocol)
        if self.traffic == Traffic.AUTO:
            reactive = two_stage and protocol == Protocol.EPDMS
            return replace(self, traffic=Traffic.REACTIVE if reactive else Traffic.LOG_REPLAY)
        if self.traffic == Traffic.REACTIVE and protocol == Protocol.PDMS:
            raise ValueError(
                "traffic 'reactive' needs the EPDMS protocol (NAVSIM v1 PDMS is log replay only)"
            )
        return self

    @classmethod
    def for_mode(cls, mode: EvalMode | str, **overrides: object) -> ScorerConfig:
        """The default configuration with every quirk switch (scorer, PDM-Closed, simulator) on `mode`."""
        m = _as_mode(mode, "mode")
        sim = overrides.pop("simulator", None) or SimulatorConfig()
        return cls(mode=m, simulator=replace(sim, mode=m), **overrides)  # type: ignore[arg-type]

    @property
    def ddc_window_steps(self) -> int:
        """DDC window length in steps (10)."""
        return int(self.driving_direction_horizon / self.simulator.dt)

    @property
    def lk_steps(self) -> int:
        """LK consecutive steps (20): ceil(2.0 / 0.1) evaluates to 20 in floating point."""
        return math.ceil(self.lane_keeping_horizon_window / self.simulator.dt)

    @property
    def ttc_offsets(self) -> tuple[int, ...]:
        """TTC projection offsets in steps ({0, 3, 6, 9}); the factor 10 is hard-coded in NAVSIM."""
        return tuple(range(0, int(self.future_collision_horizon_window * 10), self.ttc_step_stride))


@dataclass(frozen=True)
class PDMClosedConfig:
    """PDM-Closed planner constants (NAVSIM metric caching, §10 of the spec)."""

    lateral_offsets: tuple[float, ...] = (-1.0, 1.0)
    """Lateral offsets of the extra paths, m (left positive); the centerline itself always comes first,
    so proposals are ordered [centerline, -1 m, +1 m] x speed fractions and ties go to the centerline."""
    speed_limit_fractions: tuple[float, ...] = (0.2, 0.4, 0.6, 0.8, 1.0)
    """IDM target speeds as fractions of the lane speed limit."""
    fallback_speed_limit: float = 15.0
    """Speed limit when the starting lane has none, m/s."""
    min_gap: float = 1.0
    """IDM minimum gap, m."""
    headway_time: float = 1.5
    """IDM desired time headway, s."""
    accel_max: float = 1.5
    """IDM maximum acceleration, m/s^2."""
    decel_max: float = 3.0
    """IDM comfortable deceleration, m/s^2."""
    idm_exponent: float = 10.0
    """IDM acceleration exponent."""
    num_poses: int = 50
    """Trajectory length at 0.1 s (5 s); the first 41 poses are scored."""
    lookahead: float = 150.0
    """How far along the path the leading object is searched, m."""


@dataclass(frozen=True)
class EvaluationSettings:
    """How to score: protocol, filter and the scorer / planner constants."""

    protocol: Protocol = Protocol.EPDMS
    """EPDMS (v2) or PDMS (v1)."""
    human_filter: bool = True
    """Apply NAVSIM's v2 human filter on stage-1 scenes."""
    scorer: ScorerConfig = field(default_factory=ScorerConfig)
    """Scorer, simulator and vehicle constants."""
    pdm_closed: PDMClosedConfig = field(default_factory=PDMClosedConfig)
    """EP reference planner constants."""
