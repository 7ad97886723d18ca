"""``uavfire eval``'s team metrics: known values on hand-built trajectories, what an episode's
row gives against the env's own distances, the summary's coverage curve; the divided-team
baseline keeps one drone on the fire and sends the other sweeping."""

from __future__ import annotations

import numpy as np
import pytest

from uavfire.evaluation import WATCH_TOLERANCE, coverage_summary, evaluate, summarize, team_metrics

D_STAR = 1.0  # RewardConfig.optimal_distance


def sweeper(steps: int) -> tuple[np.ndarray, np.ndarray]:
    """A drone flying lanes away from the fire: its distance (m) and the team's cells viewed,
    three new cells a step until the 200-cell floor is seen."""
    distance = 4.0 + 3.0 * np.abs(np.sin(np.arange(steps) / 20.0))
    viewed = np.minimum(12 + 3 * np.arange(steps), 200)
    return distance, viewed


def test_a_drone_parked_at_d_star_watches_every_step():
    steps = 300
    far, viewed = sweeper(steps)
    distances = np.column_stack([np.full(steps, D_STAR), far])
    metrics = team_metrics(distances, viewed, D_STAR)
    assert metrics["nearest_distance_to_fire"] == pytest.approx(D_STAR)
    assert metrics["watched_fraction"] == 1.0
    assert metrics["coverage_curve"] == [159, 200, 200, 200, 200, 200]  # after steps 50, 100, …, 300


def test_steps_before_the_first_sighting_do_not_count():
    # unknown for 40 steps, then drone 0 holds 1 m too far for 40 steps, then d* for 120
    far, viewed = sweeper(200)
    near = np.concatenate([np.full(40, np.inf), np.full(40, D_STAR + 1.0), np.full(120, D_STAR)])
    far[:40] = np.inf
    metrics = team_metrics(np.column_stack([near, far]), viewed, D_STAR)
    assert metrics["nearest_distance_to_fire"] == pytest.approx(D_STAR + 0.25)
    assert metrics["watched_fraction"] == pytest.approx(0.75)
    assert len(metrics["coverage_curve"]) == 4


def test_the_nearest_drone_counts_and_the_bound_is_inclusive():
    # the two drones take turns near the fire: the nearer is at d* + 0.5 m or at 3 m
    first = np.array([D_STAR + WATCH_TOLERANCE, 6.0, 3.0, 6.0])
    second = np.array([6.0, D_STAR + WATCH_TOLERANCE, 6.0, 3.0])
    metrics = team_metrics(np.column_stack([first, second]), [5, 6, 7, 8], D_STAR, every=2)
    assert metrics["watched_fraction"] == 0.5
    assert metrics["nearest_distance_to_fire"] == pytest.approx((2 * (D_STAR + WATCH_TOLERANCE) + 6.0) / 4)
    assert metrics["coverage_curve"] == [6, 8]


def test_no_sighting_gives_no_distance_and_no_fraction():
    metrics = team_metrics(np.full((60, 2), np.inf), np.arange(60), D_STAR)
    assert metrics["nearest_distance_to_fire"] is None and metrics["watched_fraction"] is None
    assert metrics["coverage_curve"] == [49]


def test_the_summary_curve_counts_an_early_end_at_its_final_cells():
    rows = [
        {"crash": "", "success": True, "cells_viewed": 120, "coverage_curve": [40, 80, 120]},
        {"crash": "fire", "success": False, "cells_viewed": 50, "coverage_curve": [30]},
        {"crash": "", "success": False, "cells_viewed": 9},  # a row from before the team metrics
    ]
    assert coverage_summary(rows) == {"50": 35.0, "100": 65.0, "150": 85.0}
    summary = summarize(rows, scenario=1, policy="x", seed=0)
    assert summary["watched_fraction"] == {"mean": None, "sd": None}  # no row has it
    assert summary["coverage_curve"] == coverage_summary(rows)


@pytest.mark.parametrize("policy", ["orbit", "divided"])
def test_an_episode_row_follows_the_env_distances(make_env, policy):
    """Scenario 1 has one fire: after its sighting, the nearest known fire is the nearest
    lit fire, so the row's metrics are team_metrics of the env's own per-drone distances."""
    from uavfire.baselines import make_baseline

    steps = 120
    summary, rows = evaluate(1, policy, episodes=1, seed=5, overrides={"max_steps": steps}, progress=False)
    env = make_env(1, seed=5, curriculum_level=5, max_steps=steps)
    team = make_baseline(policy, env)
    obs, _ = env.reset(seed=5)
    team.reset()
    distances, viewed = [], []
    for _ in range(steps):
        obs, _, terminated, truncated, infos = env.step(team(obs))
        known = infos[0]["fires_seen"] > 0
        distances.append([info["distance_to_fire"] if known else np.inf for info in infos])
        viewed.append(infos[0]["tiles_viewed"])
        if terminated or truncated:
            break
    expected = team_metrics(distances, viewed, env.reward_config.optimal_distance)
    row = rows[0]
    assert row["nearest_distance_to_fire"] == pytest.approx(expected["nearest_distance_to_fire"])
    assert row["watched_fraction"] == pytest.approx(expected["watched_fraction"])
    assert row["coverage_curve"] == expected["coverage_curve"] and len(row["coverage_curve"]) == 2
    assert np.all(np.diff(row["coverage_curve"]) >= 0)
    assert row["coverage_curve"][-1] <= row["cells_viewed"]
    assert summary["coverage_curve"] == {"50": row["coverage_curve"][0], "100": row["coverage_curve"][1]}
