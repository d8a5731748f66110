"""``generate_sample``: one scene token as a pure function of (split, index, seed, config)."""

from __future__ import annotations

import copy
import hashlib
from collections import OrderedDict
from dataclasses import dataclass, field

import numpy as np

from superad_contracts import SPLITS, SceneSample
from superad_eval.types import ScoringScene
from superad_scenes.ambiguity import Ambiguity, draw_ambiguity
from superad_scenes.camera import camera_rig
from superad_scenes.config import SceneConfig
from superad_scenes.degrade import degrade
from superad_scenes.frames import FRAME_DT, Frames, extract_frames
from superad_scenes.geometry import poses_to_local
from superad_scenes.render import render_cameras
from superad_scenes.scenarios import Episode, branch, build_episode, run_episode
from superad_scenes.scoring import build_scoring_scene
from superad_scenes.traffic import Simulation, Vehicle
from superad_scenes.visibility import bev_visibility

_SPLIT_IDS = {s: i for i, s in enumerate(SPLITS)}


@dataclass(frozen=True)
class SlotInfo:
    """Where a split index lands: its world group and role within a navhard two-stage group."""

    group: int
    """World index (one simulated world per group)."""
    role: str
    """'original', or for navhard: 'previous' (stage 1, 0.5 s earlier), 'stage1', 'stage2' (follows
    stage1's plan) and 'stage2_prev' (the same synthetic log 0.5 s earlier, following 'previous')."""
    member: int
    """navhard stage-2 follow-up number (0-based); 0 otherwise."""


def navhard_group_size(cfg: SceneConfig) -> int:
    """Tokens per navhard group: two stage-1 frames (t and t - 0.5 s) plus a pair per stage-2 follow-up."""
    return 2 + 2 * cfg.stage2_per_scene


def slot(split: str, index: int, cfg: SceneConfig) -> SlotInfo:
    """Map a split index to its world and role."""
    if split not in _SPLIT_IDS:
        raise ValueError(f"unknown split {split!r}; choose one of {SPLITS}")
    if not isinstance(index, int | np.integer) or index < 0:
        raise ValueError(f"scene index must be a non-negative integer, got {index!r}")
    if split != "navhard":
        return SlotInfo(int(index), "original", 0)
    group, m = divmod(int(index), navhard_group_size(cfg))
    if m == 0:
        return SlotInfo(group, "previous", 0)
    if m == 1:
        return SlotInfo(group, "stage1", 0)
    member, side = divmod(m - 2, 2)
    return SlotInfo(group, "stage2" if side == 0 else "stage2_prev", member)


#: Start of a stage-2 follow-up (global s): near the stage-1 plan's 4 s endpoint; its prev side is 0.5 s
#: earlier. The branch leaves the base world 1 s before the prev side's 1.5 s history starts, so the speed
#: change it applies has settled into a jerk-limited response before any history frame, and the sideways
#: ease spreads over 3 s (a step change inside the history is a comfort failure no planner can undo).
STAGE2_START = 4.0
STAGE2_BRANCH = STAGE2_START - 0.5 - 1.5 - 1.0


def scene_token(split: str, seed: int, group: int, role: str, member: int) -> str:
    """Hex token: 16 characters for original scenes, 17 for synthetic stage-2 scenes (NAVSIM's rule)."""
    digest = hashlib.sha256(f"{split}/{seed}/{group}/{role}/{member}".encode()).hexdigest()
    return digest[:17] if role.startswith("stage2") else digest[:16]


def _rngs(split: str, seed: int, group: int) -> tuple[np.random.Generator, np.random.Generator]:
    ss = np.random.SeedSequence([int(seed) & 0xFFFFFFFF, _SPLIT_IDS[split], int(group)])
    world, render = ss.spawn(2)
    return np.random.default_rng(world), np.random.default_rng(render)


def _ambiguity(split: str, seed: int, group: int, cfg: SceneConfig) -> Ambiguity:
    """The world group's boundary ambiguity, from its own stream (the third child of the group's seed
    sequence), so that drawing it shifts neither the world's nor the renderer's draws."""
    ss = np.random.SeedSequence([int(seed) & 0xFFFFFFFF, _SPLIT_IDS[split], int(group)])
    return draw_ambiguity(np.random.default_rng(ss.spawn(3)[2]), cfg.degradation)


def _objects_at(frames: Frames, k: int) -> list[tuple[str, str, np.ndarray, float, float, float]]:
    return [
        (frames.ids[i], frames.types[i], frames.boxes[k, i, :3], frames.boxes[k, i, 3], frames.boxes[k, i, 4],
         float(frames.heights[i]))
        for i in range(len(frames.ids))
    ]  # fmt: skip


@dataclass
class SimulatedScene:
    """A scene before rendering: its world, 2 Hz frames (3 history frames, t0, then the future), role."""

    episode: Episode
    """Map, actors, scenario, weather."""
    frames: Frames
    """Frames at t0 - 1.5 s .. t0 + horizon; index 3 is the sample's t0."""
    slot: SlotInfo
    """World group and navhard role."""
    t0: float
    """Global time of the sample's current frame."""
    num_future: int
    """Future frames kept for scoring."""
    render_rng: np.random.Generator
    """The rng the renderer and degradations draw from."""


@dataclass
class _BaseWorld:
    """A navhard group's world simulated to ``STAGE2_START``, shared by every token of the group."""

    episode: Episode
    """Map, actors (their logs run to STAGE2_START), scenario, weather; read-only once stored."""
    sim: Simulation
    """The simulation that produced the logs; stage-2 branches restart from its vehicles."""
    rng_state: dict
    """``bit_generator.state`` of the world rng after the run: every branch starts from this state."""
    branches: dict[int, list[Vehicle]] = field(default_factory=dict)
    """Stage-2 member -> the vehicles of its branch (read-only once stored): both tokens of a pair
    (stage2 and stage2_prev) follow the same branch, a pure function of the base world and the member's
    draws, so the second token reads the first one's instead of simulating it again."""


#: Recently simulated navhard base worlds, keyed by (seed, group, config hash). A group's 8 tokens are
#: consecutive indices (and land in one cache shard), so a couple of entries serve a sequential build.
_BASE_WORLDS: OrderedDict[tuple[int, int, str], _BaseWorld] = OrderedDict()
_BASE_WORLDS_MAX = 2


def clear_world_cache() -> None:
    """Forget the stored navhard base worlds (the next token of every group simulates its world again)."""
    _BASE_WORLDS.clear()


def _navhard_base(seed: int, group: int, cfg: SceneConfig) -> tuple[_BaseWorld, np.random.Generator]:
    """The group's base world (simulated once per group) and its render rng.

    Every navhard role runs the same world from T_START: stage 1 to its horizon (3.5 s or 4.0 s) and the
    stage-2 follow-ups to STAGE2_START before branching. The simulation is causal (a longer run only adds
    later log entries and later rng draws), so one run to STAGE2_START holds every role's frames, and
    restoring the rng state reproduces the draws each branch made when it re-simulated the world itself.
    """
    world_rng, render_rng = _rngs("navhard", seed, group)
    key = (int(seed), int(group), cfg.config_hash())
    base = _BASE_WORLDS.get(key)
    if base is None:
        ep = build_episode("navhard", world_rng, cfg)
        sim = run_episode(ep, world_rng, until=STAGE2_START)
        base = _BaseWorld(ep, sim, copy.deepcopy(world_rng.bit_generator.state))
        _BASE_WORLDS[key] = base
        while len(_BASE_WORLDS) > _BASE_WORLDS_MAX:
            _BASE_WORLDS.popitem(last=False)
    else:
        _BASE_WORLDS.move_to_end(key)
    return base, render_rng


def _restored_rng(state: dict) -> np.random.Generator:
    bit_gen = getattr(np.random, state["bit_generator"])()
    bit_gen.state = copy.deepcopy(state)
    return np.random.Generator(bit_gen)


def simulate_scene(split: str, index: int, seed: int, config: SceneConfig) -> SimulatedScene:
    """Build and simulate the world of one scene token (deterministic in its inputs).

    navhard tokens share their group's base world (see ``_navhard_base``): the returned episode is the
    stored one, so treat it as read-only.
    """
    cfg = config
    info = slot(split, index, cfg)
    if split == "navhard":
        return _simulate_navhard(info, seed, cfg)
    world_rng, render_rng = _rngs(split, seed, info.group)
    ep: Episode = build_episode(split, world_rng, cfg)
    num_future = cfg.num_future_safe if split == "navsafe" else cfg.num_future
    t0 = 0.0
    sim = run_episode(ep, world_rng, until=t0 + num_future * FRAME_DT)
    times = t0 + FRAME_DT * np.arange(-3, num_future + 1)
    frames = extract_frames(ep.map, sim.vehicles, ep.pedestrians, times)
    return SimulatedScene(ep, frames, info, t0, num_future, render_rng)


def _simulate_navhard(info: SlotInfo, seed: int, cfg: SceneConfig) -> SimulatedScene:
    base, render_rng = _navhard_base(seed, info.group, cfg)
    ep, num_future = base.episode, 8
    vehicles = base.sim.vehicles
    t0 = -0.5 if info.role == "previous" else 0.0
    if info.role.startswith("stage2"):
        t0 = STAGE2_START if info.role == "stage2" else STAGE2_START - 0.5
        vehicles = base.branches.get(info.member)
        if vehicles is None:
            # Follow-ups start near plausible 4 s endpoints: eased sideways and faster/slower. Both sides
            # of a pair come from the same branch (same draws), 0.5 s apart.
            brng = np.random.default_rng(
                np.random.SeedSequence([int(seed) & 0xFFFFFFFF, 99, info.group, info.member])
            )
            amount = float(brng.uniform(0.3, 1.0))
            side = 1.0 if brng.random() < 0.5 else -1.0
            speed_scale = float(brng.uniform(0.8, 1.2))
            horizon = STAGE2_START + num_future * FRAME_DT
            parent = copy.copy(base.sim)
            parent.rng = _restored_rng(base.rng_state)
            follow_up = branch(parent, STAGE2_BRANCH, STAGE2_START, amount, side, speed_scale, horizon)
            vehicles = base.branches[info.member] = follow_up.vehicles
    times = t0 + FRAME_DT * np.arange(-3, num_future + 1)
    frames = extract_frames(ep.map, vehicles, ep.pedestrians, times)
    return SimulatedScene(ep, frames, info, t0, num_future, render_rng)


@dataclass(frozen=True)
class _Identity:
    """A token's names in its split: its own token, log, timestamp and two-stage links."""

    token: str
    """The scene token."""
    log_name: str
    """Synthetic log name (one per world group)."""
    timestamp: float
    """Timestamp (s) of the current frame."""
    parent: str
    """Stage-2: the stage-1 token it follows ('' otherwise)."""
    previous: str
    """The token 0.5 s earlier in the same log ('' where none is kept)."""


def _identity(split: str, seed: int, info: SlotInfo, t0: float) -> _Identity:
    group_token = {r: scene_token(split, seed, info.group, r, 0) for r in ("previous", "stage1")}
    partner = scene_token(split, seed, info.group, "stage2_prev", info.member)
    return _Identity(
        token=scene_token(split, seed, info.group, info.role, info.member),
        log_name=f"{split}-log-{info.group:06d}",
        timestamp=1.0e6 + 1000.0 * info.group + t0,
        parent={"stage2": group_token["stage1"], "stage2_prev": group_token["previous"]}.get(info.role, ""),
        previous={"stage1": group_token["previous"], "stage2": partner}.get(info.role, ""),
    )


def _scoring_scene(sim: SimulatedScene, ident: _Identity) -> ScoringScene:
    return build_scoring_scene(
        token=ident.token, log_name=ident.log_name, timestamp_s=ident.timestamp, rmap=sim.episode.map,
        frames=sim.frames, t0_index=3, num_future=sim.num_future,
        stage=2 if sim.slot.role.startswith("stage2") else 1, parent_token=ident.parent,
        previous_token=ident.previous, scenario_type=sim.episode.scenario,
    )  # fmt: skip


@dataclass(frozen=True)
class ExpertScene:
    """A token's scoring inputs and its expert's own plan, without sensors (for scoring the expert)."""

    scoring: ScoringScene
    """What superad-eval scores (stage-2 scenes have no human trajectory, as in NAVSIM)."""
    trajectory: np.ndarray
    """float32 ``(8, 3)``: the expert's next 8 rear-axle poses in the t = 0 ego frame (the sample's
    ``trajectory``, also on stage-2 scenes, where the expert drives on from the follow-up's start)."""
    lane_follow: np.ndarray
    """bool ``(8,)``: M_gt of those poses (the sample's ``lane_follow``)."""


def expert_scene(split: str, index: int, seed: int, config: SceneConfig) -> ExpertScene:
    """The token's scoring scene and expert plan, byte-equal to ``generate_scene``'s, without rendering."""
    sim = simulate_scene(split, index, seed, config)
    frames = sim.frames
    future = frames.ego[4:12]
    return ExpertScene(
        _scoring_scene(sim, _identity(split, seed, sim.slot, sim.t0)),
        poses_to_local(future[:, :3], frames.ego[3, :3]).astype(np.float32),
        frames.ego_follow[4:12].copy(),
    )


def generate_scene(
    split: str, index: int, seed: int, config: SceneConfig
) -> tuple[SceneSample, ScoringScene]:
    """The model sample and the scoring inputs of one scene token (pure: same inputs, same bytes)."""
    cfg = config
    sim = simulate_scene(split, index, seed, cfg)
    ep, frames, info, t0, render_rng = sim.episode, sim.frames, sim.slot, sim.t0, sim.render_rng
    k0 = 3
    pose = frames.ego[k0, :3]
    ident = _identity(split, seed, info, t0)

    # Sensors.
    objects = _objects_at(frames, k0)
    ambiguity = _ambiguity(split, seed, info.group, cfg)
    clean, depth, _ = render_cameras(cfg, ep.map, pose, objects, render_rng, ambiguity=ambiguity)
    images, clarity = degrade(clean, depth, ep.weather, ep.severity, float(frames.ego[k0, 3]), render_rng)
    cams = camera_rig(cfg)

    # Targets.
    from superad_scenes.targets import CENTERLINE, agent_targets, bev_semantic, map_elements

    boxes_ego = np.zeros((len(frames.ids), 5))
    if frames.ids:
        boxes_ego[:, :3] = poses_to_local(frames.boxes[k0, :, :3], pose)
        boxes_ego[:, 3:] = frames.boxes[k0, :, 3:]
    road = np.zeros(cfg.bev.shape, bool)
    bev = bev_semantic(ep.map, pose, cfg.bev, boxes_ego, frames.types, cfg.centerline_width, road_out=road)
    # Occluders are the boxes the renderer drew: those within its range.
    drawn = np.hypot(boxes_ego[:, 0], boxes_ego[:, 1]) <= cfg.render_range
    occluders = np.concatenate([boxes_ego, np.asarray(frames.heights, np.float64)[:, None]], axis=1)[drawn]
    visibility = bev_visibility(cfg.bev, cams, clarity, occluders, road, bev == CENTERLINE, ambiguity)
    a_boxes, a_mask, a_labels = agent_targets(boxes_ego, frames.types, cfg.bev, cfg.max_agents)
    polylines, m_labels, m_mask = map_elements(ep.map, pose, cfg.map_range, cfg.map_elements, cfg.map_points)
    future = frames.ego[k0 + 1 : k0 + 9]
    command = np.zeros(4, np.float32)
    command[int(frames.ego_command[k0])] = 1.0
    status = np.concatenate([command, frames.ego[k0, 3:5], frames.ego[k0, 5:7]]).astype(np.float32)
    stage = {"previous": 1, "stage1": 1, "stage2": 2, "stage2_prev": 2}.get(info.role, 0)
    metadata = {
        "scenario_type": ep.scenario,
        "weather": ep.weather,
        "severity": round(float(ep.severity), 4),
        "log_name": ident.log_name,
        "timestamp": ident.timestamp,
        "stage": stage,
        "parent_token": ident.parent,
        "previous_token": ident.previous,
        "role": info.role,
        "index": int(index),
        "seed": int(seed),
        "cameras": [c.name for c in cfg.cameras],
        **ambiguity.tags(),
        **{k: v if not isinstance(v, np.generic) else v.item() for k, v in ep.info.items()},
    }
    sample = SceneSample(
        token=ident.token,
        split=split,
        images=images,
        intrinsics=np.stack([c.K for c in cams]).astype(np.float32),
        cam_to_ego=np.stack([c.cam_to_ego for c in cams]).astype(np.float32),
        bev_semantic=bev,
        bev_visibility=visibility,
        agent_boxes=a_boxes,
        agent_mask=a_mask,
        agent_labels=a_labels,
        map_polylines=polylines,
        map_labels=m_labels,
        map_mask=m_mask,
        trajectory=poses_to_local(future[:, :3], pose).astype(np.float32),
        lane_follow=frames.ego_follow[k0 + 1 : k0 + 9].copy(),
        ego_status=status,
        metadata=metadata,
    ).validate(cfg.max_agents)
    return sample, _scoring_scene(sim, ident)


def generate_sample(split: str, index: int, seed: int, config: SceneConfig) -> SceneSample:
    """One scene's SceneSample (see ``generate_scene`` for the scoring inputs as well)."""
    return generate_scene(split, index, seed, config)[0]
