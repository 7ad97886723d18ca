"""Hashes of what the simulation, the policies and the commands compute, to compare two
checkouts: a refactor that changes no behaviour leaves every hash as it was.

    PYTHONPATH=CHECKOUT python .ci/behaviour_hashes.py WORK_DIR > CHECKOUT.json
    python .ci/behaviour_hashes.py --compare A.json B.json

Run it from outside both checkouts (``cd WORK_DIR``), so that ``PYTHONPATH`` alone decides
which ``uavfire`` is imported (the first entry of the output names its file).  What is
hashed, each under its own key:

- ``env/…``: seeded episodes of every scenario (1…7) under a fixed random action sequence:
  the observations, actions, rewards, end flags and infos, byte for byte; also other
  drones, the controller's fidelity options, the kinematic drone and solid bounds;
- ``baseline/…``: each heuristic baseline flying every scenario (observations, actions, rewards);
- ``untrained/…``: the untrained APE2 network of the default recipe (APE2 selection and its
  actor alone) flying every scenario, and ``uavfire eval``'s summary of it;
- ``trained/…``: a tiny ``uavfire train`` run (its metrics.csv less the wall time, its
  validation.csv and best.json, the chosen model's weights) and that model flying;
- ``frames/…``: ``uavfire figures scenarios`` and ``uavfire render`` pictures (decoded pixels);
- ``help/…``: every command's ``--help``.
"""

from __future__ import annotations

import csv
import hashlib
import json
import os
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np

STEPS = 80
SCENARIOS = (1, 2, 3, 4, 5, 6, 7)
TINY = {
    "net_arch": [16, 16],
    "batch_size": 32,
    "checkpoint_every": 2,
    "trajectory_every": 2,
    "buffer_size": 5000,
    "validation_every": 2,
    "validation_episodes": 2,
    "env_overrides": {"crash_probability": 0.0},
}


class Digest:
    def __init__(self) -> None:
        self.hash = hashlib.sha256()

    def arrays(self, *values) -> None:
        for value in values:
            value = np.ascontiguousarray(value)
            self.hash.update(f"{value.dtype}{value.shape}".encode())
            self.hash.update(value.tobytes())

    def data(self, value) -> None:
        self.hash.update(json.dumps(value, sort_keys=True, default=repr).encode())

    def hex(self) -> str:
        return self.hash.hexdigest()[:16]


def rollout(env, act, seeds, steps: int = STEPS) -> str:
    """Episodes reset with ``seeds``, ``act(obs, t)`` choosing the actions; the digest of all."""
    digest = Digest()
    for seed in seeds:
        obs, infos = env.reset(seed=seed)
        digest.arrays(obs)
        digest.data(infos)
        for t in range(steps):
            actions = np.asarray(act(obs, t), dtype=np.float64).reshape(env.num_drones, 3)
            obs, rewards, terminated, truncated, infos = env.step(actions)
            digest.arrays(actions, obs, rewards)
            digest.data([terminated, truncated, infos])
            if terminated or truncated:
                break
    env.close()
    return digest.hex()


def fixed_actions(seed: int, drones: int = 2):
    table = np.random.default_rng(seed).uniform(-1.0, 1.0, (STEPS, drones, 3))
    return lambda obs, t: table[t]


def env_hashes(out: dict) -> None:
    from uavfire.env import FireTeamEnv

    for scenario in SCENARIOS:
        env = FireTeamEnv(scenario, num_drones=2, seed=scenario)
        out[f"env/s{scenario}"] = rollout(env, fixed_actions(scenario), (100 + scenario, 200 + scenario))
    variants = {
        "s5-3drones": (5, 3, {}),
        "s6-1drone": (6, 1, {}),
        "s6-fidelity": (
            6,
            2,
            {"dynamics_params": {"motor_time_constant": 0.03, "gust_intensity": 0.5, "ground_effect": True}},
        ),
        "s6-wind": (6, 2, {"dynamics_params": {"wind": [1.0, -0.5, 0.0]}}),
        "s5-kinematic": (5, 2, {"dynamics": "kinematic"}),
        "s5-cf2": (5, 2, {"dynamics": "cf2"}),
        "s6-solid": (6, 2, {"bounds": "solid"}),
        "s4-velocity": (4, 2, {"observe_velocity": True, "curriculum_level": 3}),
    }
    for name, (scenario, drones, overrides) in variants.items():
        env = FireTeamEnv(scenario, num_drones=drones, seed=7, **overrides)
        out[f"env/{name}"] = rollout(env, fixed_actions(len(name), drones), (300, 301))


def baseline_hashes(out: dict) -> None:
    from uavfire.baselines import BASELINES, make_baseline
    from uavfire.env import FireTeamEnv

    for scenario in SCENARIOS:
        for name in BASELINES:
            env = FireTeamEnv(scenario, num_drones=2, seed=0, curriculum_level=5)
            team = make_baseline(name, env, seed=3)

            def act(obs, t, team=team):
                if t == 0 and callable(getattr(team, "reset", None)):
                    team.reset()
                return team(obs)

            out[f"baseline/s{scenario}/{name}"] = rollout(env, act, (1000 + scenario,), steps=60)


def train_config():
    try:
        from uavfire.models.config import TrainConfig
    except ImportError:
        from uavfire.training.config import TrainConfig
    return TrainConfig


def policy_hashes(out: dict, prefix: str, factory, overrides: dict, scenario: int, seeds) -> None:
    from uavfire.env import FireTeamEnv

    env = FireTeamEnv(scenario, num_drones=2, seed=0, **{"curriculum_level": 5, **overrides})
    team = factory(env, 0)
    out[prefix] = rollout(env, lambda obs, t: team(obs), seeds)


def untrained_hashes(out: dict) -> None:
    from uavfire.evaluation import evaluate, untrained_policy

    TrainConfig = train_config()
    for scenario in SCENARIOS:
        config = TrainConfig(scenario=scenario)
        for selection in (None, "actor", "ape2-paper"):
            if selection == "ape2-paper" and scenario not in (2, 5):
                continue
            factory, overrides = untrained_policy(config, max_steps=STEPS, selection=selection)
            name = selection or "default"
            policy_hashes(out, f"untrained/s{scenario}/{name}", factory, overrides, scenario, (50 + scenario,))
        if scenario in (1, 6, 7):
            factory, overrides = untrained_policy(config, max_steps=40)
            summary, rows = evaluate(
                scenario, factory, episodes=2, seed=1000, overrides=overrides, progress=False, label="u"
            )
            digest = Digest()
            digest.data([summary, rows])
            out[f"untrained/s{scenario}/eval-summary"] = digest.hex()


def cli(*args: str, cwd: Path) -> subprocess.CompletedProcess:
    env = {**os.environ, "COLUMNS": "100", "TQDM_DISABLE": "1"}
    return subprocess.run(
        [sys.executable, "-m", "uavfire.cli", *args], cwd=cwd, env=env, capture_output=True, text=True
    )


def trained_hashes(out: dict, work: Path) -> Path:
    import yaml

    from uavfire.evaluation import checkpoint_policy, evaluate

    (work / "tiny.yaml").write_text(yaml.safe_dump(TINY))
    run = work / "run"
    result = cli(
        "train",
        "--scenario",
        "6",
        "--episodes",
        "6",
        "--max-steps",
        "15",
        "--learning-starts",
        "40",
        "--no-video",
        "--config",
        str(work / "tiny.yaml"),
        "--out",
        str(run),
        cwd=work,
    )
    if result.returncode != 0:
        raise SystemExit(f"uavfire train failed: {result.stderr[-2000:]}")
    with open(run / "metrics.csv", newline="") as handle:
        rows = [{k: v for k, v in row.items() if k != "wall_time_s"} for row in csv.DictReader(handle)]
    digest = Digest()
    digest.data(rows)
    out["trained/metrics"] = digest.hex()
    # A model file's sha256 differs from run to run (SB3's data entry holds its start time and
    # memory addresses): the tables are hashed without it, the files by their other entries.
    with open(run / "validation.csv", newline="") as handle:
        rows = [{k: v for k, v in row.items() if k != "sha256"} for row in csv.DictReader(handle)]
    digest = Digest()
    digest.data(rows)
    out["trained/validation"] = digest.hex()
    record = json.loads((run / "models" / "best.json").read_text())
    record["validation"].pop("sha256")
    digest = Digest()
    digest.data(record)
    out["trained/best"] = digest.hex()
    for path in sorted((run / "models").glob("*.zip")):
        digest = Digest()
        with zipfile.ZipFile(path) as archive:
            for name in sorted(n for n in archive.namelist() if n != "data"):
                digest.data(name)
                digest.hash.update(archive.read(name))
        out[f"trained/models/{path.name}"] = digest.hex()
    out["trained/figures"] = " ".join(sorted(p.name for p in (run / "figures").glob("*.png")))
    best = run / "models" / "best.zip"
    for selection in (None, "actor"):
        factory, overrides = checkpoint_policy(best, 6, max_steps=STEPS, selection=selection)
        team = factory(None, 0)
        digest = Digest()
        for name, tensor in sorted(team.model.policy.state_dict().items()):
            digest.data(name)
            digest.arrays(tensor.cpu().numpy())
        out["trained/weights"] = digest.hex()
        name = selection or "default"
        policy_hashes(out, f"trained/s6/{name}", factory, overrides, 6, (60, 61))
        summary, rows = evaluate(6, factory, episodes=2, seed=1000, overrides=overrides, progress=False, label="t")
        digest = Digest()
        digest.data([summary, rows])
        out[f"trained/s6/{name}/eval-summary"] = digest.hex()
    return best


def picture_hash(path: Path) -> str:
    import imageio.v3 as iio

    digest = Digest()
    digest.arrays(iio.imread(path) if path.suffix == ".png" else np.stack(list(iio.imiter(path))))
    return digest.hex()


def frame_hashes(out: dict, work: Path, model: Path | None) -> None:
    folder = work / "scenarios"
    size = ("--width", "160", "--height", "120")
    result = cli("figures", "scenarios", "--out", str(folder), *size, "--no-antialias", cwd=work)
    if result.returncode != 0:
        out["frames/scenarios"] = f"failed: {result.stderr.strip()[-300:]}"
        return
    for path in sorted(folder.glob("*.png")):
        out[f"frames/scenarios/{path.name}"] = picture_hash(path)
    takes = {"orbit": ("--policy", "orbit"), "untrained": ("--policy", "untrained")}
    if model is not None:
        takes["checkpoint"] = ("--checkpoint", str(model))
    for name, source in takes.items():
        video = work / f"{name}.mp4"
        size = ("--width", "64", "--height", "48")
        result = cli("render", "--scenario", "6", *source, "--steps", "4", *size, "--out", str(video), cwd=work)
        out[f"frames/render/{name}"] = picture_hash(video) if result.returncode == 0 else "failed"


def help_hashes(out: dict, work: Path) -> None:
    from uavfire.cli import COMMANDS

    for name in COMMANDS:
        out[f"help/{name}"] = hashlib.sha256(cli(name, "--help", cwd=work).stdout.encode()).hexdigest()[:16]
    for what in ("run", "sweep", "scenarios"):
        text = cli("figures", what, "--help", cwd=work).stdout
        out[f"help/figures-{what}"] = hashlib.sha256(text.encode()).hexdigest()[:16]


def compare(a: Path, b: Path) -> int:
    left, right = json.loads(a.read_text()), json.loads(b.read_text())
    keys = [k for k in left if k != "uavfire"] + [k for k in right if k not in left and k != "uavfire"]
    differ = [k for k in keys if left.get(k) != right.get(k)]
    print(f"{a}: {left.get('uavfire')}\n{b}: {right.get('uavfire')}")
    print(f"{len(keys) - len(differ)} of {len(keys)} hashes equal")
    for key in differ:
        print(f"  DIFFERS {key}: {left.get(key)} vs {right.get(key)}")
    return 1 if differ else 0


def main() -> int:
    if sys.argv[1:2] == ["--compare"]:
        return compare(Path(sys.argv[2]), Path(sys.argv[3]))
    work = Path(sys.argv[1]).resolve()
    work.mkdir(parents=True, exist_ok=True)
    os.environ.setdefault("MUJOCO_GL", "egl")
    import torch

    torch.set_num_threads(1)
    import uavfire

    out: dict = {"uavfire": uavfire.__file__}
    env_hashes(out)
    baseline_hashes(out)
    untrained_hashes(out)
    model = trained_hashes(out, work)
    frame_hashes(out, work, model)
    help_hashes(out, work)
    print(json.dumps(out, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
