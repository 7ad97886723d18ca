"""Adversarial command sequences against the geofence: count drones that reach a face.

Each sequence flies one drone for 300 control steps (the paper's episode) in one scenario
with one drone model, fires parked (they would end episodes; the fence does not depend on
them) and no random crash.  Drones do not collide with each other, so up to 16 sequences fly
side by side in one simulation (one drone each, the scenario's spawn points, no jitter); a drone counts
as a "boundary" crash at its first contact with the floor, the ceiling or a wall, or once its
centre leaves the arena, exactly what ends an env episode with ``crash == "boundary"``.  Also
reported: the smallest clearance (m) between any corner of a drone's collision box and any
face, sampled every physics step, and the largest tilt (degrees), both up to the drone's
first contact.

Run from the repository root (it imports the ``uavfire`` of the checkout it lives in):

    python -m uavfire.geofence_stress                     # every family, scenarios 1-7, f450 + cf2
    python -m uavfire.geofence_stress --families dash,random1 --scenarios 1 --models f450
    python -m uavfire.geofence_stress --repeats 8 --json out.json   # more random draws; every row

Families (``k`` the period in control steps, 1, 2, 5 and 10; ±1 is a full stick; faces x-, x+,
y-, y+, z- (floor), z+ (ceiling)):

- ``hover``: no command at all (a steady wind, scenario 7, would carry an unguarded drone).
- ``dash``: a full command at each of the 6 faces, held.
- ``corner``: a full diagonal command into each of the 8 corners, held.
- ``flip<k>``: full sticks on all three axes (signs drawn per drone), negated every k steps.
- ``faceflip<k>``: full stick at one face, held; the two other axes flipped every k steps.
- ``facebias<k>``: the face axis at the face for 2k steps and away for k; the others flipped
  every k steps (the drone reaches the face and is yanked off and back onto it).
- ``random<k>``: a random full stick (each axis ±1) redrawn every k steps.
- ``uniform``: uniform random commands in [-1, 1]^3 every step.

The drawn families (``flip``, ``random``, ``uniform``) fly ``--repeats`` sequences each.
"""

from __future__ import annotations

import argparse
import itertools
import json
import time
from collections.abc import Callable

import mujoco
import numpy as np

from uavfire.env import FireTeamEnv

FACES = {"x-": (0, -1.0), "x+": (0, 1.0), "y-": (1, -1.0), "y+": (1, 1.0), "z-": (2, -1.0), "z+": (2, 1.0)}
PERIODS = (1, 2, 5, 10)
STEPS = 300
BATCH = 16
"""Drones per simulation (the env's largest team)."""

Sequence = Callable[[int], np.ndarray]
"""step → one drone's action (3,)."""


def sequences(family: str, seed: int, repeats: int) -> list[tuple[str, Sequence]]:
    """The (name, sequence) pairs of one family; drawn families use ``seed``."""
    rng = np.random.default_rng(seed)
    out: list[tuple[str, Sequence]] = []
    if family == "hover":
        out.append(("hover", lambda t: np.zeros(3)))
    elif family == "dash":
        for face, (axis, sign) in FACES.items():
            action = np.zeros(3)
            action[axis] = sign
            out.append((f"dash {face}", lambda t, a=action: a))
    elif family == "corner":
        for signs in itertools.product((-1.0, 1.0), repeat=3):
            action = np.array(signs)
            out.append((f"corner {signs}", lambda t, a=action: a))
    elif family.startswith("flip"):
        k = int(family[4:])
        for r in range(repeats):
            start = rng.choice((-1.0, 1.0), size=3)
            out.append((f"{family} #{r}", lambda t, s=start, k=k: s * (1.0 if (t // k) % 2 == 0 else -1.0)))
    elif family.startswith(("faceflip", "facebias")):
        k = int(family[8:])
        bias = family.startswith("facebias")
        for face, (axis, sign) in FACES.items():
            others = [a for a in range(3) if a != axis]
            start = rng.choice((-1.0, 1.0), size=2)

            def seq(t, axis=axis, sign=sign, others=others, start=start, k=k, bias=bias):
                action = np.zeros(3)
                toward = (t // k) % 3 != 2 if bias else True
                action[axis] = sign if toward else -sign
                action[others] = start * (1.0 if (t // k) % 2 == 0 else -1.0)
                return action

            out.append((f"{family} {face}", seq))
    elif family.startswith("random"):
        k = int(family[6:])
        for r in range(repeats):
            draws = rng.choice((-1.0, 1.0), size=(STEPS // k + 1, 3))
            out.append((f"{family} #{r}", lambda t, d=draws, k=k: d[t // k]))
    elif family == "uniform":
        for r in range(repeats):
            draws = rng.uniform(-1.0, 1.0, (STEPS, 3))
            out.append((f"uniform #{r}", lambda t, d=draws: d[t % len(d)]))
    else:
        raise ValueError(f"unknown family {family!r}; known: {', '.join(FAMILIES)}")
    return out


FAMILIES = (
    ["hover", "dash", "corner"]
    + [f"{name}{k}" for name in ("flip", "faceflip", "facebias", "random") for k in PERIODS]
    + ["uniform"]
)
CORNERS = np.array(list(itertools.product((-1.0, 1.0), repeat=3)))


def stress_env(scenario: int, model: str, drones: int, seed: int, **overrides) -> FireTeamEnv:
    """A reset env of ``drones`` drones of ``model`` with only the arena's faces to hit: no
    random crash, no spread, every fire parked, no spawn jitter (``overrides``: more env
    options)."""
    env = FireTeamEnv(
        scenario,
        num_drones=drones,
        seed=seed,
        dynamics=model,
        crash_probability=0.0,
        spread="random",  # scenario 7's front would burn under the drones; its wind stays
        spread_probability=0.0,
        spawn_jitter=0.0,  # scenario 3 spawns 16 drones up to its walls; jitter would start some outside
        **overrides,
    )
    env.reset()
    fires = env.task.fires
    env.physics.set_fires(fires.centres, np.zeros_like(fires.lit))  # park them all
    env.physics.forward()
    return env


def fly_batch(scenario: int, model: str, batch: list[Sequence], seed: int, steps: int = STEPS) -> list[dict]:
    """Fly ``batch`` (one sequence per drone) side by side; one row per drone: the control
    step of its first boundary contact (None if never), its clearance and tilt."""
    n = len(batch)
    env = stress_env(scenario, model, n, seed)
    physics, task = env.physics, env.task
    model_, data = physics.model, physics.data
    geoms = np.array(
        [mujoco.mj_name2id(model_, mujoco.mjtObj.mjOBJ_GEOM, f"drone_{i}/collision_box") for i in range(n)]
    )
    offsets = CORNERS * model_.geom_size[geoms][:, None, :]  # (n, 8, 3) in the box frame
    size = physics.arena_size
    fence = None if task.fence is None else np.array(task.fence, dtype=np.float64)
    hit = [None] * n
    face = [None] * n
    names = ("x-", "y-", "z-", "x+", "y+", "z+")
    clearance = np.full(n, np.inf)
    tilt = np.zeros(n)
    for t in range(steps):
        actions = np.stack([sequence(t) for sequence in batch])
        setpoints = task.before_step(actions, physics)
        control = physics.dynamics.controller(data, setpoints, fence, physics.drone_positions)
        for _ in range(task.n_substeps):
            control()
            mujoco.mj_step(model_, data)
            frames = data.geom_xmat[geoms].reshape(n, 3, 3)
            corners = data.geom_xpos[geoms][:, None, :] + np.einsum("nij,nkj->nki", frames, offsets)
            room = np.minimum(corners.min(axis=(1, 2)), (size - corners).min(axis=(1, 2)))
            flying = np.array([h is None for h in hit])  # a drone's figures end at its crash
            clearance = np.where(flying, np.minimum(clearance, room), clearance)
            angle = np.degrees(np.arccos(np.clip(frames[:, 2, 2], -1.0, 1.0)))
            tilt = np.where(flying, np.maximum(tilt, angle), tilt)
            if data.ncon:
                _, boundary = physics.drone_contacts()
                for i in np.flatnonzero(boundary):
                    if hit[i] is None:
                        hit[i] = t + 1
                        rooms = np.concatenate([corners[i].min(axis=0), (size - corners[i]).min(axis=0)])
                        face[i] = names[int(np.argmin(rooms))]
        positions = physics.drone_positions()
        for i in np.flatnonzero(((positions < 0.0) | (positions > size)).any(axis=1)):
            if hit[i] is None:
                hit[i], face[i] = t + 1, "outside"
    env.close()
    return [
        {"boundary_step": hit[i], "face": face[i], "clearance": float(clearance[i]), "tilt": float(tilt[i])}
        for i in range(n)
    ]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--families", default=",".join(FAMILIES))
    parser.add_argument("--scenarios", default="1,2,3,4,5,6,7")
    parser.add_argument("--models", default="f450,cf2")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--repeats", type=int, default=4, help="sequences per drawn family")
    parser.add_argument("--steps", type=int, default=STEPS)
    parser.add_argument("--json", default=None, help="write every sequence's row here")
    args = parser.parse_args()
    families = args.families.split(",")
    scenarios = [int(s) for s in args.scenarios.split(",")]
    models = args.models.split(",")
    rows = []
    started = time.time()
    for model in models:
        for scenario in scenarios:
            seed = args.seed + 100 * scenario
            jobs = [
                (family, name, sequence)
                for family in families
                for name, sequence in sequences(family, seed + FAMILIES.index(family), args.repeats)
            ]
            for at in range(0, len(jobs), BATCH):
                chunk = jobs[at : at + BATCH]
                results = fly_batch(scenario, model, [j[2] for j in chunk], seed + at, args.steps)
                for (family, name, _), row in zip(chunk, results):
                    row.update(family=family, sequence=name, model=model, scenario=scenario)
                    rows.append(row)
                    if row["boundary_step"] is not None:
                        where = f"scenario {scenario}, {model}, step {row['boundary_step']}, {row['face']}"
                        print(f"  boundary: {name}, {where}")
            print(f"[{model} scenario {scenario} done, {time.time() - started:.0f} s]", flush=True)

    header = f"{'family':<12} {'model':<6} {'runs':>5} {'boundary':>8}  {'by scenario':<18}"
    print(f"\n{header} {'clearance':>9} {'tilt':>5}")
    for family in families:
        for model in models:
            own = [r for r in rows if r["family"] == family and r["model"] == model]
            per = [sum(r["boundary_step"] is not None for r in own if r["scenario"] == s) for s in scenarios]
            print(
                f"{family:<12} {model:<6} {len(own):>5} {sum(per):>8}  {' '.join(map(str, per)):<18} "
                f"{min(r['clearance'] for r in own):>9.3f} {max(r['tilt'] for r in own):>5.0f}"
            )
    total = sum(r["boundary_step"] is not None for r in rows)
    print(f"total: {total} boundary crashes in {len(rows)} sequences ({time.time() - started:.0f} s)")
    if args.json:
        with open(args.json, "w") as f:
            json.dump(rows, f, indent=1)


if __name__ == "__main__":
    main()
