"""The ten reward components: a hand-computed case each, the sum, the ablations."""

import numpy as np
import pytest

from tests.conftest import fly
from uavfire.observation import decode, encode
from uavfire.reward import (
    COMPONENTS,
    TERMS,
    ExplorationGrid,
    RewardConfig,
    RewardModel,
    StepInputs,
    WelfordNormalizer,
    proximity_shape,
)

ARENA = np.array([20.0, 10.0, 10.0])


def inputs(n=1, **fields) -> StepInputs:
    base = dict(
        positions=np.tile([5.5, 5.5, 3.0], (n, 1)),
        previous_positions=np.tile([5.5, 5.5, 3.0], (n, 1)),
        actions=np.zeros((n, 3)),
        distance_to_fire=np.full(n, 4.0),
        nearest_fire_centre=np.tile([10.0, 5.5], (n, 1)),
        discoveries=np.zeros(n, dtype=int),
        collided=np.zeros(n, dtype=bool),
        safety_margin=0.5,
        max_step_length=1.0,
        box_half_extent=0.25,
        arena_size=ARENA,
    )
    base.update(fields)
    return StepInputs(**base)


def model(n=1, **config) -> RewardModel:
    config.setdefault("normalize_after", 10**9)  # raw values unless a test wants Welford
    return RewardModel(RewardConfig(**config), n, ARENA)


def test_component_and_term_names():
    assert len(COMPONENTS) == 10 and "regeneration" in COMPONENTS
    assert set(TERMS) - set(COMPONENTS) == {"collision"}


def test_proximity_peaks_at_optimal_distance():
    d = np.linspace(0.0, 6.0, 6001)
    values = proximity_shape(d, margin=0.5, optimal=1.0, sigma=1.0, danger=1.0)
    assert d[np.argmax(values)] == pytest.approx(1.0)
    assert proximity_shape(np.array([2.0]), 0.5, 1.0, 1.0, 1.0)[0] == pytest.approx(np.exp(-0.5))
    # Inside the margin the danger ramp bites: at d = 0.25 with margin 0.5, half the penalty.
    inside = proximity_shape(np.array([0.25]), 0.5, 1.0, 1.0, 1.0)[0]
    assert inside == pytest.approx(np.exp(-(0.75**2) / 2) - 0.5)


def test_proximity_term_weighted_1_5():
    reward = model()
    _, terms = reward.compute(inputs(distance_to_fire=np.array([1.0])))
    assert terms["proximity"][0] == pytest.approx(1.5)


def test_cell_pays_once_then_regrows_at_set_rate():
    grid = ExplorationGrid((20.0, 10.0), 1.0, rate=0.01)
    cell = grid.cells(np.array([[3.5, 4.5, 2.0]]))
    np.testing.assert_array_equal(cell, [[3, 4]])
    assert grid.visit(cell)[0] == 1.0
    for expected in (0.01, 0.01, 0.01):
        grid.regenerate()
        assert grid.visit(cell)[0] == pytest.approx(expected)
    for _ in range(50):
        grid.regenerate()
    assert grid.visit(cell)[0] == pytest.approx(0.5)
    assert grid.cells_visited == 1 and grid.values.size == 200


def test_exploration_shared_by_the_team():
    reward = model(2)
    same_cell = np.array([[5.5, 5.5, 3.0], [5.6, 5.4, 3.0]])
    _, terms = reward.compute(inputs(2, positions=same_cell, previous_positions=same_cell))
    np.testing.assert_allclose(terms["exploration"], [0.6, 0.6])  # 1.2 × value 1, split
    # A cell one drone visited is spent for the other too.
    _, terms = reward.compute(
        inputs(2, positions=np.array([[5.5, 5.5, 3.0], [15.5, 5.5, 3.0]]), previous_positions=same_cell)
    )
    np.testing.assert_allclose(terms["exploration"], [1.2 * 0.01, 1.2])


def test_regeneration_disabled_leaves_visited_cells_at_zero():
    reward = model(disabled_rewards=("regeneration",))
    reward.compute(inputs())
    for _ in range(20):
        _, terms = reward.compute(inputs())
        assert terms["exploration"][0] == 0.0


def test_energy_is_action_change_above_its_moving_average():
    reward = model(energy_ema=0.5, energy_weight=1.0)
    _, terms = reward.compute(inputs(actions=np.array([[1.0, 0, 0]])))
    assert terms["energy"][0] == pytest.approx(-1.0)  # change 1, baseline 0
    _, terms = reward.compute(inputs(actions=np.array([[1.0, 0, 0]])))
    assert terms["energy"][0] == 0.0  # no change
    _, terms = reward.compute(inputs(actions=np.array([[-1.0, 0, 0]])))
    # baseline now 0.5·(0.5·1) = 0.25 after two updates; change 4 → 3.75
    assert terms["energy"][0] == pytest.approx(-3.75)
    assert RewardConfig().energy_weight == 1e-6


def test_edge_penalty_near_any_face():
    reward = model()
    _, terms = reward.compute(inputs())
    assert terms["edge"][0] == 0.0
    near_wall = np.array([[0.75, 5.5, 3.0]])  # box face 0.5 m from x = 0: half the margin
    _, terms = reward.compute(inputs(positions=near_wall, previous_positions=near_wall))
    assert terms["edge"][0] == pytest.approx(-0.25)
    near_ceiling = np.array([[10.0, 5.5, 9.75]])
    _, terms = reward.compute(inputs(positions=near_ceiling, previous_positions=near_ceiling))
    assert terms["edge"][0] == pytest.approx(-0.5)


@pytest.mark.parametrize("distance, movement, stationary", [(0.74, 0.0, -0.1), (0.76, 0.1, 0.0)])
def test_movement_bonus_switches_at_0_75(distance, movement, stationary):
    reward = model()
    start = np.array([[5.0, 5.0, 3.0]])
    _, terms = reward.compute(inputs(previous_positions=start, positions=start + [[0.0, distance, 0.0]]))
    assert terms["movement"][0] == pytest.approx(movement)
    assert terms["stationary"][0] == pytest.approx(stationary)


def test_discovery_bonus_once_per_fire(make_env):
    # Both drones fly toward the centre fire: whoever sees it first is paid, once.
    env = make_env(1, seed=0, max_steps=40)
    env.reset()
    total, paid_steps = 0.0, 0
    for _ in range(40):
        _, _, terminated, truncated, infos = env.step(np.array([[0.4, 0, 0], [-0.4, 0, 0]]))
        paid = sum(info["reward_terms"]["discovery"] for info in infos)
        total += paid
        paid_steps += paid > 0
        if terminated or truncated:
            break
    assert infos[0]["fires_seen"] == 1
    assert total == pytest.approx(5.0) and paid_steps == 1


def test_lateral_pays_tangential_not_radial_motion():
    reward = model()
    start = np.array([[8.0, 5.5, 3.0]])
    common = dict(previous_positions=start, distance_to_fire=np.array([1.5]))
    _, tangential = reward.compute(inputs(positions=start + [[0.0, 0.8, 0.0]], **common))
    _, radial = reward.compute(inputs(positions=start + [[0.8, 0.0, 0.0]], **common))
    _, far = reward.compute(
        inputs(
            positions=start + [[0.0, 0.8, 0.0]], previous_positions=start, distance_to_fire=np.array([5.0])
        )
    )
    assert tangential["lateral"][0] == pytest.approx(0.2 * 0.8)
    assert radial["lateral"][0] == pytest.approx(0.0, abs=1e-12)
    assert far["lateral"][0] == 0.0


@pytest.mark.parametrize("distance, bonus", [(1.0, 0.2), (1.49, 0.2), (0.51, 0.2), (1.6, 0.0), (0.3, 0.0)])
def test_optimal_distance_bonus(distance, bonus):
    _, terms = model().compute(inputs(distance_to_fire=np.array([distance])))
    assert terms["optimal"][0] == pytest.approx(bonus)


def test_collision_penalty():
    _, terms = model().compute(inputs(collided=np.array([True])))
    assert terms["collision"][0] == -100.0


def test_welford_matches_numpy_and_starts_after_threshold():
    rng = np.random.default_rng(0)
    data = rng.normal([1.0, -2.0, 5.0], [0.5, 2.0, 3.0], size=(2500, 3))
    normalizer = WelfordNormalizer(3, start_after=2000, center=True)
    normalizer.update(data[:1999])
    assert normalizer.normalize(np.array([3.0, 3.0, 3.0])).tolist() == [3.0, 3.0, 3.0]
    normalizer.update(data[1999:])
    np.testing.assert_allclose(normalizer.mean, data.mean(axis=0))
    np.testing.assert_allclose(normalizer.variance, data.var(axis=0, ddof=1))
    np.testing.assert_allclose(
        normalizer.normalize(data[:5]), (data[:5] - data.mean(0)) / data.std(0, ddof=1), rtol=1e-6
    )
    scale_only = WelfordNormalizer(3, 2000)
    scale_only.update(data)
    np.testing.assert_allclose(scale_only.normalize(data[:5]), data[:5] / data.std(0, ddof=1), rtol=1e-6)
    clone = WelfordNormalizer(3, 2000, center=True)
    clone.load_state_dict(normalizer.state_dict())
    np.testing.assert_array_equal(clone.normalize(data[:3]), normalizer.normalize(data[:3]))


def test_env_normaliser_state_round_trips(make_env):
    env = make_env(6, seed=0, normalize_after=50)
    env.reset()
    for _ in range(40):
        _, _, terminated, truncated, _ = env.step(np.zeros((2, 3)))
    state = env.state_dict()
    assert state["reward"]["normalizer"]["count"] == 80
    other = make_env(6, seed=0, normalize_after=50)
    other.load_state_dict(state)
    assert other.state_dict() == state


@pytest.mark.parametrize("scenario", [1, 2, 3, 4, 5, 6])
def test_terms_sum_to_reward_over_random_flight(make_env, scenario):
    env = make_env(scenario, seed=scenario, normalize_after=100, spread_probability=0.01)
    rng = np.random.default_rng(scenario)
    env.reset()
    seen_terms = set()
    for _ in range(400):
        _, rewards, terminated, truncated, infos = env.step(rng.uniform(-1, 1, (2, 3)))
        for drone, info in enumerate(infos):
            terms = info["reward_terms"]
            assert set(terms) == set(TERMS)
            assert sum(terms.values()) == pytest.approx(rewards[drone], abs=1e-12)
            seen_terms |= {name for name, value in terms.items() if value != 0}
        if terminated or truncated:
            env.reset()
    assert {"proximity", "exploration", "energy", "stationary"} <= seen_terms


@pytest.mark.parametrize("component", [c for c in COMPONENTS if c != "regeneration"])
def test_each_ablation_zeroes_exactly_its_term(make_env, component):
    # Scenario 1 flown the same way with and without the component: drone 0 climbs toward
    # the ceiling (edge) near the fire, drone 1 races at the fire (movement, collision).
    totals = {}
    for disabled in ((), (component,)):
        env = make_env(
            1, seed=0, disabled_rewards=disabled, normalize_after=5, spawn_x=(5.0, 18.0), spawn_altitude=8.0
        )
        env.reset()
        sums = dict.fromkeys(TERMS, 0.0)
        rng = np.random.default_rng(0)
        for step in range(60):
            action = np.array([[0.4, 0.35 + 0.05 * np.sin(step), 0.5], [-1.0, 0.0, 0.0]])
            action[0] += rng.uniform(-0.1, 0.1, 3)
            _, _, terminated, truncated, infos = env.step(action)
            for info in infos:
                for name, value in info["reward_terms"].items():
                    sums[name] += abs(value)
            if terminated or truncated:
                break
        totals[disabled] = sums
    assert totals[()][component] > 0, f"{component} never fired in the baseline flight"
    assert totals[(component,)][component] == 0.0
    for name in TERMS:
        if name != component:
            assert totals[(component,)][name] == pytest.approx(totals[()][name]), name


def test_unknown_ablation_name_lists_valid_ones():
    with pytest.raises(ValueError, match="explorashun.*proximity"):
        RewardConfig(disabled_rewards=("explorashun",))


def test_curriculum_margin_formula():
    config = RewardConfig(base_margin=0.3)
    assert [config.safety_margin(c) for c in range(1, 6)] == pytest.approx([0.7, 0.6, 0.5, 0.4, 0.3])


def test_crash_episode_reward_includes_collision(make_env):
    env = make_env(1, seed=0, spawn_jitter=0.0)
    env.reset()
    (_, rewards, *_rest, infos), _ = fly(env, [[1.0, 0, 0], [0, 0, 0]])
    assert infos[0]["reward_terms"]["collision"] == -100.0
    assert infos[1]["reward_terms"]["collision"] == 0.0


# The predictor tests below use the 0.1 s, 10 m/s timescale they were derived for, with solid
# bounds (under the geofence the predictor ignores the faces, which cannot be hit).
FAST = {
    "control_period": 0.1,
    "dynamics_params": {"max_horizontal_speed": 10.0, "max_vertical_speed": 3.0, "velocity_gain": 2.0},
    "bounds": "solid",
}


def _velocity_obs(env, position, velocity, fire=None):
    """One drone's observation with its velocity, through the layout's encoder."""
    position = np.asarray([position], dtype=np.float64)
    fires = np.zeros((1, 0, 3)) if fire is None else np.array([[[fire[0], fire[1], 5.0]]])
    spec = env.observation_spec
    return encode(spec, position, np.zeros(1), position, fires, np.asarray([velocity], dtype=np.float64))


def test_predictor_models_the_velocity_lag_when_velocity_is_observed(make_env):
    env = make_env(1, observe_velocity=True, **FAST)
    predictor = env.reward_predictor
    obs = _velocity_obs(env, (10.0, 5.0, 5.0), (0.0, 0.0, 0.0))
    step, velocity = predictor._motion(decode(env.observation_spec, obs), np.array([[1.0, 0.0, 0.0]]))
    # From rest a full command gains (10 m/s)(1 − e^(−0.1/0.5)) = 1.81 m/s, capped by the
    # tilt limit at 6.87 m/s² × 0.1 s = 0.687 m/s; the step covers half of that speed.
    assert velocity[0, 0] == pytest.approx(0.687, abs=1e-3)
    assert step[0, 0] == pytest.approx(0.5 * 0.687 * 0.1, abs=1e-4)
    kinematic = make_env(1, **FAST).reward_predictor
    seen = decode(kinematic.spec, obs[:, :58])
    assert kinematic._motion(seen, np.array([[1.0, 0.0, 0.0]]))[0][0, 0] == pytest.approx(1.0)


def test_predictor_prefers_braking_when_a_wall_is_near(make_env):
    env = make_env(1, observe_velocity=True, **FAST)
    obs = _velocity_obs(env, (16.0, 5.0, 5.0), (9.0, 0.0, 0.0))  # 3.75 m from x = 20 at 9 m/s
    scores = env.reward_predictor(np.repeat(obs, 3, axis=0), np.array([[1.0, 0, 0], [0, 0, 0], [-1.0, 0, 0]]))
    assert scores[2] >= scores[1] > scores[0]  # both brakes saturate the tilt limit
    # At rest in the middle of the arena nothing overruns: only the movement terms differ.
    calm = _velocity_obs(env, (10.0, 5.0, 5.0), (0.0, 0.0, 0.0))
    calm_scores = env.reward_predictor(np.repeat(calm, 2, axis=0), np.array([[1.0, 0, 0], [-1.0, 0, 0]]))
    assert calm_scores[0] == calm_scores[1] == pytest.approx(-0.1)


def test_predictor_vetoes_a_dash_at_the_fire(make_env):
    env = make_env(1, observe_velocity=True, **FAST)
    fire = (10.0, 5.0)
    obs = _velocity_obs(env, (6.0, 5.0, 3.0), (6.0, 0.0, 0.0), fire=fire)  # 3.5 m from the surface
    dash, hold = env.reward_predictor(np.repeat(obs, 2, axis=0), np.array([[1.0, 0, 0], [-1.0, 0, 0]]))
    assert hold > dash and dash < -5


def test_predictor_brakes_for_every_known_fire_not_only_the_nearest(make_env):
    env = make_env(4, observe_velocity=True, **FAST)
    spec = env.observation_spec
    position = np.array([[10.0, 5.0, 3.0]])
    velocity = np.array([[6.0, 0.0, 0.0]])  # heading for the fire 3.5 m ahead
    behind, ahead = [9.0, 5.0, 5.0], [14.0, 5.0, 5.0]  # the nearest is behind: no threat
    both = encode(spec, position, np.zeros(1), position, np.array([[behind, ahead]]), velocity)
    nearest_only = encode(spec, position, np.zeros(1), position, np.array([[behind]]), velocity)
    actions = np.array([[1.0, 0, 0], [-1.0, 0, 0]])
    dash, brake = env.reward_predictor(np.repeat(both, 2, axis=0), actions)
    assert brake > dash and dash < -5
    alone = env.reward_predictor(np.repeat(nearest_only, 2, axis=0), actions)
    assert alone[0] > -5  # with only the fire behind it, the same dash overruns nothing


def test_team_proximity_pays_only_the_drone_nearest_the_fire():
    distances = np.array([3.0, 1.0, 1.0])  # drone 1 and 2 tie: the lower index is paid
    paper = model(3).compute(inputs(3, distance_to_fire=distances))[1]["proximity"]
    team = model(3, team_proximity=True).compute(inputs(3, distance_to_fire=distances))[1]["proximity"]
    np.testing.assert_allclose(team, [0.0, paper[1], 0.0])
    assert paper[0] > 0 and paper[2] == paper[1] == pytest.approx(1.5)
    # one drone: its own proximity, as the paper's
    alone = model(1, team_proximity=True).compute(inputs(1, distance_to_fire=np.array([1.0])))[1]
    assert alone["proximity"][0] == pytest.approx(1.5)
    # the other terms are untouched
    for name in TERMS:
        if name != "proximity":
            np.testing.assert_array_equal(
                model(3).compute(inputs(3, distance_to_fire=distances))[1][name],
                model(3, team_proximity=True).compute(inputs(3, distance_to_fire=distances))[1][name],
            )


def test_the_predictor_pays_team_proximity_only_where_the_drone_will_be_nearest(make_env):
    """The immediate-reward predictor of ``team_proximity``: a candidate earns the proximity
    term only if it leaves the drone at least as near the fire as its teammate is."""
    paper = make_env(6, observe_velocity=False)
    team = make_env(6, observe_velocity=False, team_proximity=True)
    spec = team.observation_spec
    fire = np.array([[[10.0, 5.0, 5.0]]])
    radius = spec.fire_radius + spec.box_half_extent
    drone = np.array([[10.0 - radius - 1.0, 5.0, 3.0]])  # at d* from the surface
    stay = np.zeros((1, 3))
    for mate_gap, paid in ((3.0, True), (0.2, False)):
        mate = np.array([[10.0 + radius + mate_gap, 5.0, 3.0]])
        obs = encode(spec, drone, np.zeros(1), mate, fire)
        expected = paper.reward_predictor(obs, stay)
        got = team.reward_predictor(obs, stay)
        if paid:
            np.testing.assert_allclose(got, expected)
        else:  # at d* the raw proximity is its peak, 1: the prediction is that much lower
            assert got[0] == pytest.approx(expected[0] - RewardConfig().proximity_weight)
    # alone (its teammate is itself) or with no fire known: the paper's prediction
    alone = encode(spec, drone, np.zeros(1), drone, fire)
    np.testing.assert_allclose(team.reward_predictor(alone, stay), paper.reward_predictor(alone, stay))
    blind = encode(spec, drone, np.zeros(1), drone + 2.0, np.zeros((1, 0, 3)))
    np.testing.assert_allclose(team.reward_predictor(blind, stay), paper.reward_predictor(blind, stay))


def test_team_watch_pays_every_fire_watching_term_only_to_the_nearest_drone():
    distances = np.array([3.0, 1.0, 1.2])  # all three within the lateral range; drone 1 nearest
    sideways = np.tile([5.5, 6.3, 3.0], (3, 1))  # 0.8 m across the line to the fire, each
    step = inputs(3, distance_to_fire=distances, positions=sideways)
    paper = model(3).compute(step)[1]
    watch = model(3, team_watch=True).compute(step)[1]
    for name in ("proximity", "lateral", "optimal"):
        np.testing.assert_allclose(watch[name], [0.0, paper[name][1], 0.0], err_msg=name)
    assert paper["lateral"][2] > 0 and paper["optimal"][2] > 0 and paper["lateral"][1] > 0
    for name in TERMS:  # what a drone earns by anything else is the paper's
        if name not in ("proximity", "lateral", "optimal"):
            np.testing.assert_array_equal(watch[name], paper[name], err_msg=name)
    alone = model(1, team_watch=True).compute(inputs(1, distance_to_fire=np.array([1.0])))[1]
    assert alone["optimal"][0] == pytest.approx(RewardConfig().optimal_bonus)


def test_the_predictor_pays_team_watch_only_where_the_drone_will_be_nearest(make_env):
    paper = make_env(6, observe_velocity=False)
    watch = make_env(6, observe_velocity=False, team_watch=True)
    spec = watch.observation_spec
    fire = np.array([[[10.0, 5.0, 5.0]]])
    radius = spec.fire_radius + spec.box_half_extent
    drone = np.array([[10.0 - radius - 1.0, 5.0, 3.0]])  # at d*: proximity's peak and the optimal bonus
    mate = np.array([[10.0 + radius + 0.2, 5.0, 3.0]])  # nearer the fire than the drone
    obs = encode(spec, drone, np.zeros(1), mate, fire)
    stay = np.zeros((1, 3))
    config = RewardConfig()
    expected = paper.reward_predictor(obs, stay)[0] - config.proximity_weight - config.optimal_bonus
    assert watch.reward_predictor(obs, stay)[0] == pytest.approx(expected)
    far = encode(spec, drone, np.zeros(1), mate + np.array([[3.0, 0, 0]]), fire)  # the drone is nearest
    np.testing.assert_allclose(watch.reward_predictor(far, stay), paper.reward_predictor(far, stay))


def test_team_roles_pays_the_watching_terms_to_drone_0_and_only_the_danger_ramp_to_scouts():
    distances = np.array([1.0, 0.1, 3.0])  # drone 1 inside the 0.5 m margin, drone 2 in lateral range
    sideways = np.tile([5.5, 6.3, 3.0], (3, 1))
    step = inputs(3, distance_to_fire=distances, positions=sideways)
    paper = model(3).compute(step)[1]
    roles = model(3, team_roles=True).compute(step)[1]
    for name in ("proximity", "lateral", "optimal"):
        assert roles[name][0] == pytest.approx(paper[name][0]), name
        assert roles[name][2] == 0.0, name
    assert paper["lateral"][2] > 0 and paper["proximity"][2] > 0
    # the scout inside the margin pays the danger ramp, (0.5 - 0.1) / 0.5 of the danger penalty
    config = RewardConfig()
    assert roles["proximity"][1] == pytest.approx(-config.proximity_weight * config.danger_penalty * 0.8)
    assert roles["optimal"][1] == 0.0 and roles["lateral"][1] == 0.0
    for name in TERMS:
        if name not in ("proximity", "lateral", "optimal"):
            np.testing.assert_array_equal(roles[name], paper[name], err_msg=name)
    # a drone alone is its own watcher
    alone = model(1, team_roles=True).compute(inputs(1, distance_to_fire=np.array([1.0])))[1]
    assert alone["proximity"][0] == pytest.approx(config.proximity_weight)


def test_team_roles_needs_the_role_input_and_excludes_the_distance_watchers(make_env):
    with pytest.raises(ValueError, match="observe_role=true"):
        make_env(6, team_roles=True)
    for other in ("team_proximity", "team_watch"):
        with pytest.raises(ValueError, match="set only one of the three"):
            RewardConfig(team_roles=True, **{other: True})
    with pytest.raises(ValueError, match="team_roles"):
        RewardConfig(team_roles="yes")


def test_the_predictor_and_ape2_give_team_roles_scouts_their_part(make_env):
    """Under ``team_roles`` the predictor pays a scout no proximity or optimal bonus (the
    danger ramp still), drone 0 the paper's; APE2 keeps a scout's search candidates while a
    fire is known and drops drone 0's."""
    from uavfire.agents.ape2 import search_candidates

    paper = make_env(6, observe_velocity=False, observe_role=True)
    roles = make_env(6, observe_velocity=False, observe_role=True, team_roles=True)
    spec = roles.observation_spec
    fire = np.array([[[10.0, 5.0, 5.0]]] * 2)
    radius = spec.fire_radius + spec.box_half_extent
    drones = np.array([[10.0 - radius - 1.0, 5.0, 3.0], [10.0 + radius + 1.0, 5.0, 3.0]])  # both at d*
    obs = encode(spec, drones, np.zeros(2), drones[::-1], fire, roles=np.array([0.0, 1.0]))
    stay = np.zeros((2, 3))
    config = RewardConfig()
    expected = paper.reward_predictor(obs, stay)
    got = roles.reward_predictor(obs, stay)
    assert got[0] == pytest.approx(expected[0])
    assert got[1] == pytest.approx(expected[1] - config.proximity_weight - config.optimal_bonus)
    inside = drones.copy()
    inside[1, 0] = 10.0 + radius + 0.1  # the scout 0.1 m from the surface: the danger ramp
    obs_inside = encode(spec, inside, np.zeros(2), inside[::-1], fire, roles=np.array([0.0, 1.0]))
    # inside the margin the scout loses the Gaussian and keeps the ramp (no optimal bonus at 0.1 m)
    gaussian = np.exp(-((0.1 - config.optimal_distance) ** 2) / (2 * config.proximity_sigma**2))
    np.testing.assert_allclose(
        roles.reward_predictor(obs_inside, stay)[1],
        paper.reward_predictor(obs_inside, stay)[1] - config.proximity_weight * gaussian,
        atol=1e-5,  # the observation's float32 positions
    )
    assert roles.reward_predictor(obs_inside, stay)[1] < got[1]
    _, valid = search_candidates(obs, roles.reward_predictor)
    np.testing.assert_array_equal(valid, [False, True])
    _, valid = search_candidates(obs, paper.reward_predictor)
    np.testing.assert_array_equal(valid, [False, False])
