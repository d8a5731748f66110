"""benchmarks/gpu_check.sh --tiny runs the GPU check's code on the CPU and writes the JSON it promises."""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
from pathlib import Path

#: section -> key -> accepted types (None allowed only where the CPU has no such figure).
SCHEMA: dict[str, dict[str, tuple[type, ...]]] = {
    "meta": {"tiny": (bool,), "profile": (str,), "variant": (str,), "device": (str,), "gpu": (type(None),),
             "torch": (str,), "python": (str,), "precision": (str,), "channels_last": (bool,),
             "data_build_s": (float,), "wall_s": (float,)},
    "train": {"batch_size": (int,), "num_workers": (int,), "steps_timed": (int,), "steps_per_s": (float,),
              "samples_per_s": (float,), "peak_memory_gib": (type(None),), "phase_share": (dict,),
              "oom_batch_sizes": (list,)},
    "inference": {"batch_size": (int,), "steps_2": (dict,), "steps_20": (dict,), "speedup_2_vs_20": (float,)},
    "readout": {"mc_samples": (int,), "latency_ms": (float,), "forward_ms": (float,),
                "share_of_forward": (float,)},
    "epdms": {"split": (str,), "scenes": (int,), "train_steps": (int,), "model": (float, int),
              "constant_velocity": (float, int)},
    "goals": {"fps_2_steps": (bool,), "speedup_2_vs_20": (bool,), "readout_share": (bool,)},
}  # fmt: skip
PHASES = {"data", "backbone", "bev_encoder", "seg_head_mc_loss", "detection", "vector_map", "readout",
          "planner", "backward", "optimizer", "other"}  # fmt: skip


def test_gpu_check_tiny_writes_the_json(repo_root: Path, tmp_path: Path) -> None:
    out = tmp_path / "out"
    env = {**os.environ, "PYTHON": sys.executable, "OMP_NUM_THREADS": "1"}
    done = subprocess.run(
        ["bash", str(repo_root / "benchmarks" / "gpu_check.sh"), "--tiny", "--out", str(out)],
        capture_output=True, text=True, env=env, timeout=600,
    )  # fmt: skip
    assert done.returncode == 0, done.stderr[-3000:]
    result = json.loads((out / "gpu_check.json").read_text())
    assert set(result) == {*SCHEMA, "command"} and "gpu_check.py --tiny" in result["command"]
    for section, keys in SCHEMA.items():
        assert set(result[section]) == set(keys), section
        for key, types in keys.items():
            value = result[section][key]
            assert isinstance(value, types) and not (isinstance(value, bool) and bool not in types), (
                f"{section}.{key} = {value!r} is not {types}"
            )
    meta, train, inf, readout = result["meta"], result["train"], result["inference"], result["readout"]
    assert meta["tiny"] is True and meta["device"] == "cpu" and meta["precision"] == "32-true"
    assert meta["channels_last"] is False  # off on the CPU even though the flag exists
    shares = train["phase_share"]
    assert set(shares) == PHASES and all(v >= 0 for v in shares.values())
    assert math.isclose(sum(shares.values()), 1.0, rel_tol=0.05)  # the phases cover the step
    for steps in ("steps_2", "steps_20"):
        lat = inf[steps]
        assert lat["latency_ms"] > 0 and math.isclose(lat["fps"], 1000.0 / lat["latency_ms"], rel_tol=1e-9)
    assert math.isclose(inf["speedup_2_vs_20"], inf["steps_20"]["latency_ms"] / inf["steps_2"]["latency_ms"])
    assert inf["speedup_2_vs_20"] > 1.0  # 20 DDIM steps call the decoder ten times as often as 2
    assert readout["forward_ms"] == inf["steps_2"]["latency_ms"] and 0 < readout["share_of_forward"] < 1
    epdms = result["epdms"]
    assert epdms["scenes"] == 8 and 0.0 <= epdms["model"] <= 1.0 and 0.0 <= epdms["constant_velocity"] <= 1.0
    assert result["goals"]["speedup_2_vs_20"] == (inf["speedup_2_vs_20"] >= 5.0)


def test_gpu_check_refuses_to_run_without_cuda_unless_tiny(repo_root: Path, tmp_path: Path) -> None:
    import torch

    if torch.cuda.is_available():
        return  # on a GPU machine the full check is the real thing, not a refusal
    env = {**os.environ, "PYTHON": sys.executable}
    done = subprocess.run(
        ["bash", str(repo_root / "benchmarks" / "gpu_check.sh"), "--out", str(tmp_path)],
        capture_output=True, text=True, env=env, timeout=120,
    )  # fmt: skip
    assert done.returncode != 0 and "no CUDA device" in done.stderr
