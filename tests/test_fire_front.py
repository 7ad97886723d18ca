"""The wind-driven fire front (``uavfire.front``, ``spread="front"``, scenario 7): its shape and
rates against Behave (pyrothermel) and Anderson 1983, burn-out, spotting, the env's one fire
representation, seeded reproduction, and the random rule left byte-identical."""

import hashlib
import math
from pathlib import Path

import numpy as np
import pytest

from uavfire.env import FireTeamEnv
from uavfire.front import (
    FireFront,
    SpreadRules,
    anderson_length_to_breadth,
    fire_behaviour,
    spread_rules,
)
from uavfire.scenarios import get_scenario

pyrothermel = pytest.importorskip("pyrothermel")

FRONT = get_scenario(7)
GRID = (400, 300)  # 1 m cells: room for a 120 m ellipse, so a cell is under 1 % of its size


def _rules(wind: float, direction_deg: float = 0.0, **fields) -> SpreadRules:
    return spread_rules(FRONT.with_overrides(**fields), wind, direction_deg)


def _burnt_region(rules: SpreadRules, origin: tuple[float, float], time: float) -> np.ndarray:
    """Offsets (k, 2) from ``origin`` of the cells the front has reached by ``time``."""
    front = FireFront(GRID)
    front.reset(rules, np.array([origin]))
    return front.centres[front.arrival <= time] - np.asarray(origin)


def _aspect(offsets: np.ndarray) -> float:
    """Length over breadth of a cell set: √ of its covariance's eigenvalue ratio."""
    eigen = np.linalg.eigvalsh(np.cov(offsets.T))
    return math.sqrt(eigen[1] / eigen[0])


# ------------------------------------------------------------------------------ shape and rates
def test_calm_fire_grows_isotropically():
    """No wind: over ten seeded ignition points (anywhere in a cell), the reached cells have an
    aspect ratio within 2 % of 1 and a radius within one cell of the calm rate × time."""
    rules = _rules(0.0)
    behaviour = rules.behaviour
    assert behaviour.head_rate == pytest.approx(behaviour.back_rate) == pytest.approx(behaviour.flank_rate)
    time = 30.0 / behaviour.head_rate  # a 30 m radius
    rng = np.random.default_rng(0)
    for _ in range(10):
        origin = (200.0 + rng.uniform(), 150.0 + rng.uniform())
        offsets = _burnt_region(rules, origin, time)
        assert _aspect(offsets) == pytest.approx(1.0, abs=0.02)
        radius = np.sqrt((offsets**2).sum(axis=1)).max()
        assert radius == pytest.approx(30.0, abs=1.0)


@pytest.mark.parametrize("wind", [3.0, 4.5, 6.0])
@pytest.mark.parametrize("direction", [0.0, 37.0, 90.0])
def test_wind_driven_shape_and_head_rate_match_behave(wind, direction):
    """The reached cells' length-to-breadth ratio (extent along the wind over extent across) is
    Behave's (the Anderson 1983 ratio) and their downwind reach over time is Behave's head rate,
    both within 20 % (measured: within 2 %)."""
    rules = _rules(wind, direction)
    behaviour = rules.behaviour
    time = 100.0 / (behaviour.head_rate + behaviour.back_rate)  # a 100 m long ellipse
    offsets = _burnt_region(rules, (100.5, 150.5), time)
    toward = np.array(rules.direction)
    along, across = offsets @ toward, offsets @ np.array([-toward[1], toward[0]])
    length = along.max() - along.min() + 1.0
    breadth = across.max() - across.min() + 1.0
    assert length / breadth == pytest.approx(behaviour.length_to_breadth, rel=0.2)
    assert length / breadth == pytest.approx(behaviour.length_to_breadth, rel=0.02)
    head = (along.max() + 0.5) / time
    assert head == pytest.approx(behaviour.head_rate, rel=0.2)
    assert head == pytest.approx(behaviour.head_rate, rel=0.02)
    assert (-along.min() + 0.5) / time == pytest.approx(behaviour.back_rate, rel=0.1)
    assert along.mean() > 0  # it leans downwind


def test_rates_are_behaves_and_the_ratio_is_anderson_1983():
    """The rates are pyrothermel's own numbers (20-ft wind, unsheltered), the ellipse is Behave's:
    LB from Anderson (1983) at the midflame wind, B = H (1 − e)/(1 + e), F = (H + B)/(2 LB)."""
    for wind in (0.0, 3.0, 4.5, 6.0):
        behaviour = fire_behaviour("GR2", 0.06, 0.9, wind)
        run = pyrothermel.PyrothermelRun(
            pyrothermel.FuelModel.from_existing("GR2"),
            pyrothermel.MoistureScenario(0.06, 0.07, 0.08, 0.9, 1.2),
            wind * 3.6,
            wind_input_mode="twenty_foot",
            canopy_cover=0.0,
            canopy_height=0.0,
            canopy_ratio=0.0,
        )
        head = run.run_surface_fire_in_direction_of_max_spread()
        assert behaviour.head_rate == pytest.approx(head["spread_rate"] / 3.6, rel=1e-12)
        assert behaviour.midflame_wind == pytest.approx(head["midflame_windspeed"] / 3.6, rel=1e-12)
        expected = anderson_length_to_breadth(behaviour.midflame_wind)
        assert behaviour.length_to_breadth == pytest.approx(expected, rel=1e-3)
        e = behaviour.eccentricity
        assert behaviour.back_rate == pytest.approx(behaviour.head_rate * (1 - e) / (1 + e), rel=1e-9)
        assert behaviour.rate(1.0) == pytest.approx(behaviour.head_rate, rel=1e-12)
        assert behaviour.rate(-1.0) == pytest.approx(behaviour.back_rate, rel=1e-12)
        flank = (behaviour.head_rate + behaviour.back_rate) / (2 * behaviour.length_to_breadth)
        assert behaviour.flank_rate == pytest.approx(flank)
        assert behaviour.residence_time == pytest.approx(60 * 384 / 2000)  # Anderson 1969, GR2's σ
    # Scenario 7's stated numbers: 3–6 m/s drive GR2's head at 0.07–0.19 m/s, LB 1.23–1.57.
    low, high = fire_behaviour("GR2", 0.06, 0.9, 3.0), fire_behaviour("GR2", 0.06, 0.9, 6.0)
    assert 0.07 < low.head_rate < 0.08 and 0.18 < high.head_rate < 0.2
    assert 1.2 < low.length_to_breadth < 1.25 and 1.55 < high.length_to_breadth < 1.6


def test_time_scale_and_moisture_change_the_rates():
    base = _rules(4.5)
    fast = _rules(4.5, fire_time_scale=3.0)
    assert fast.head_rate == pytest.approx(3 * base.head_rate)
    assert fast.residence_time == pytest.approx(base.residence_time / 3)
    wetter = _rules(4.5, dead_fuel_moisture=0.12)
    assert wetter.head_rate < base.head_rate
    assert _rules(4.5, fuel_model="GR4").head_rate > base.head_rate


# ------------------------------------------------------------------------------ burn-out
def _front_env(**overrides) -> FireTeamEnv:
    """Scenario 7 under a fixed wind toward +y (the fire starts at (10, 2.5)), kinematic drones
    (they ignore the wind and hold still at a zero command) and no spotting unless asked."""
    settings = {"wind_speed": 4.5, "wind_direction_deg": 90.0, "dynamics": "kinematic", "spot_rate": 0.0}
    settings.update(overrides)
    return FireTeamEnv(7, num_drones=2, seed=0, **settings)


def test_cells_burn_out_after_their_residence_and_never_relight():
    """A cell burns from the front's arrival for t_r + 1 m / r(θ), then is burnt for good; the
    lit pool slots are exactly the burning cells and ``burnt_centers`` the burnt ones."""
    env = _front_env(max_steps=200)
    env.reset(seed=0)
    task, front = env.task, env.task.front
    rules = front.rules
    source = np.array(front.ignitions[0][:2])
    offsets = front.centres - source
    distance = np.sqrt((offsets**2).sum(axis=1))
    reached = np.isfinite(front.arrival) & (distance > 0.8)
    cos = (offsets[reached] @ np.array(rules.direction)) / distance[reached]
    rate = rules.behaviour.rate(cos) * rules.time_scale
    np.testing.assert_allclose(front.duration[reached], rules.residence_time + 1.0 / rate, rtol=1e-9)
    np.testing.assert_allclose(front.arrival[reached], distance[reached] / rate, rtol=1e-9)
    ever_burnt = np.zeros(front.size, dtype=bool)
    zero = np.zeros((2, 3))
    for _ in range(200):
        _, _, terminated, truncated, _ = env.step(zero)
        now = task.fire_time
        burning = (front.arrival <= now) & (now < front.arrival + front.duration)
        burnt = front.arrival + front.duration <= now
        np.testing.assert_array_equal(task.fires.lit, burning)
        np.testing.assert_array_equal(env.snapshot()["burnt_centers"], front.centres[burnt])
        np.testing.assert_array_equal(env.snapshot()["fire_centers"], front.centres[burning])
        assert not (burning & ever_burnt).any()
        ever_burnt |= burnt
        if terminated or truncated:
            break
    assert ever_burnt.sum() > 10 and task.fires.lit.sum() > 10
    env.close()


def test_the_head_crosses_the_arena_at_behaves_rate():
    """Through the env: the farthest ignited cell downwind advances at the head rate (the slope
    of its distance over 100 steps, within 10 %: the grid moves it a cell at a time)."""
    env = _front_env(max_steps=110)
    env.reset(seed=0)
    front = env.task.front
    start_y = front.ignitions[0][1]
    zero = np.zeros((2, 3))
    times, reach = [], []
    for _ in range(100):
        env.step(zero)
        ignited = front.centres[front.arrival <= env.task.fire_time]
        times.append(env.task.fire_time)
        reach.append(ignited[:, 1].max() - start_y)
    slope = np.polyfit(times, reach, 1)[0]
    assert slope == pytest.approx(front.rules.head_rate, rel=0.1)
    assert 4.0 < reach[-1] < 7.0  # 40 s at 0.13 m/s
    env.close()


# ------------------------------------------------------------------------------ spotting
def test_embers_land_downwind_with_the_stated_distribution():
    """Ember distance = wind × a log-normal flight time (median 1 s, σ 0.5); cross-wind offset
    normal with σ = 0.2 × distance; none at all in calm air (the generator is not touched)."""
    rules = _rules(5.0, 30.0, spot_rate=60.0)  # one ember per burning cell per fire second
    front = FireFront(GRID)
    front.reset(rules, np.array([[200.5, 150.5]]))
    front.arrival[:] = 0.0  # every cell burning: 120,000 cells, a big sample
    front.duration[:] = np.inf
    rng = np.random.default_rng(1)
    landing = front.draw_embers(1.0, 0.5, rng)
    assert len(landing) == pytest.approx(0.5 * front.size, rel=0.02)  # Poisson mean
    toward = np.array(rules.direction)
    # Each ember's source cell: the same generator state replays the first two draws.
    rng = np.random.default_rng(1)
    burning = np.flatnonzero(front.burning(1.0))
    count = rng.poisson(rules.embers_per_second * 0.5 * len(burning))
    origin = front.centres[burning[rng.integers(len(burning), size=count)]]
    offsets = landing - origin
    along = offsets @ toward
    across = offsets @ np.array([-toward[1], toward[0]])
    assert (along > 0).all()
    flight = along / 5.0
    assert np.median(flight) == pytest.approx(1.0, rel=0.02)
    assert np.log(flight).std() == pytest.approx(0.5, rel=0.02)
    assert (across / along).std() == pytest.approx(0.2, rel=0.02)
    calm = FireFront((20, 10))
    calm.reset(_rules(0.0, spot_rate=60.0), np.array([[10.0, 5.0]]))
    quiet = np.random.default_rng(3)
    assert len(calm.draw_embers(1.0, 1.0, quiet)) == 0
    assert quiet.uniform() == np.random.default_rng(3).uniform()


def test_an_ember_lights_only_unburnt_cells_inside_clear_of_drones():
    rules = _rules(5.0, 0.0, spot_rate=0.0)
    front = FireFront((20, 10))
    front.reset(rules, np.array([[2.5, 5.5]]))
    # (landing point, spots lit): on the burning start cell, outside, on fresh fuel, by a drone.
    cases = [([2.4, 5.4], 0), ([25.0, 5.0], 0), ([12.5, 5.5], 1), ([16.5, 5.5], 0)]
    drones = np.array([[16.0, 5.0, 3.0]])
    for point, lit in cases:
        front.draw_embers = lambda time, dt, rng, p=point: np.array([p])
        assert front.spot(10.0, 0.4, None, drones, clearance=1.5) == lit, point
    cell = front.cell_of(np.array([12.5, 5.5]))
    assert front.arrival[cell] == 10.0 and front.burning(10.0)[cell]
    assert front.ignitions[-1] == (12.5, 5.5, 10.0)
    # The spot grows like any fire: cells just downwind of it are reached soon after.
    assert front.arrival[front.cell_of(np.array([13.5, 5.5]))] < 10.0 + 1.5 / rules.head_rate


def test_spots_fly_in_scenario_7():
    """With the default rate (0.2 embers per burning cell per fire minute) a few spots light in
    a windy episode, all downwind of the fire that threw them."""
    env = _front_env(spot_rate=0.2, wind_direction_deg=0.0, max_steps=300)
    spots = []
    for seed in range(4):
        env.reset(seed=seed)
        for _ in range(300):
            _, _, terminated, truncated, _ = env.step(np.zeros((2, 3)))
            if terminated or truncated:
                break
        spots.append(env.task.spots)
        for x, _y, time in env.task.front.ignitions[1:]:
            assert time > 0 and x > env.task.front.ignitions[0][0]  # downwind (+x) of the start
    assert sum(spots) >= 2
    env.close()


# ------------------------------------------------------------------------------ the env
def test_a_burning_cell_is_a_fire_to_physics_sensing_and_reward():
    env = _front_env()
    obs, infos = env.reset(seed=0)
    task = env.task
    assert env.observation_size == 58 and obs.shape == (2, 58)
    assert task.fires.pool_size == 200 and env.physics.spec.fire_cells
    burning = np.flatnonzero(task.fires.lit)
    assert len(burning) == 1
    centre = task.fires.centres[burning[0]]
    positions = env.physics.drone_positions().copy()
    positions[0, :2] = centre + (0.6, 0.0)  # box edge 0.35 m from the cell's centre: inside r = 0.5
    env.physics.set_drone_states(positions)
    _, rewards, terminated, _, infos = env.step(np.zeros((2, 3)))
    assert terminated and infos[0]["crash"] == "fire" and infos[0]["crashed"]
    assert rewards[0] < -50
    env.close()


def test_burnt_ground_is_safe_and_the_observation_lists_burning_cells():
    env = _front_env(max_steps=300)
    env.reset(seed=0)
    zero = np.zeros((2, 3))
    for _ in range(160):
        env.step(zero)
    task = env.task
    burnt = env.snapshot()["burnt_centers"]
    clear = [c for c in burnt if not task.fires.lit[np.abs(task.fires.centres - c).max(axis=1) < 1.5].any()]
    assert clear, "some burnt cell has no burning neighbour"
    positions = env.physics.drone_positions().copy()
    positions[0, :2] = clear[0]  # right over burnt ground
    env.physics.set_drone_states(positions)
    obs, _, terminated, _, infos = env.step(zero)
    assert not terminated and not infos[0]["crashed"]
    known = task.known & task.fires.lit
    assert known.any()
    from uavfire.observation import decode

    seen = decode(env.observation_spec, obs)
    listed = seen.fires[0][seen.fires_known[0]][:, :2]
    centres = {tuple(c) for c in np.round(task.fires.centres[known], 6)}
    assert {tuple(c) for c in np.round(listed, 6)} <= centres
    env.close()


def _digest(env: FireTeamEnv, seed: int, episodes: int = 2, steps: int = 300) -> tuple[str, list[int]]:
    """SHA-256 of the observations, rewards and final fire centres of seeded episodes under
    seeded random commands; and each episode's lit-fire count at its end."""
    digest, fires, _ = _episodes(env, seed, episodes, steps)
    return digest, fires


def _episodes(env: FireTeamEnv, seed: int, episodes: int = 2, steps: int = 300):
    """``_digest``'s SHA-256 and fire counts, and the trajectory: per step the drones'
    positions (n, 3) and rewards, and each episode's length."""
    digest = hashlib.sha256()
    rng = np.random.default_rng(seed + 100)
    fires, positions, rewards, lengths = [], [], [], []
    for episode in range(episodes):
        obs, _ = env.reset(seed=seed) if episode == 0 else env.reset()
        digest.update(obs.tobytes())
        for t in range(steps):  # noqa: B007 - t is the episode's length after the loop
            obs, reward, terminated, truncated, _ = env.step(rng.uniform(-0.6, 0.6, (env.num_drones, 3)))
            digest.update(obs.tobytes())
            digest.update(reward.tobytes())
            positions.append(env.physics.drone_positions().copy())
            rewards.append(np.array(reward, dtype=np.float64))
            if terminated or truncated:
                break
        lengths.append(t + 1)
        centres = env.snapshot()["fire_centers"]
        fires.append(len(centres))
        digest.update(centres.tobytes())
    trajectory = {
        "positions": np.array(positions),
        "rewards": np.array(rewards),
        "lengths": np.array(lengths),
    }
    return digest.hexdigest(), fires, trajectory


RANDOM_RULE_KEYS = (
    (0, ()),
    (1, (("spread_probability", 0.05),)),
    (2, (("spread_probability", 0.05), ("max_steps", 120))),
)
RANDOM_RULE_FILE = Path(__file__).parent / "data" / "random_rule.npz"
"""Scenario 2 (``spread="random"``, the F450; 2 drones, seed s, commands from seed s + 100)
under each key: the trajectories, fire counts and ``_digest`` SHA-256, and the CPU
(``llvmlite`` host name) that recorded them.  Recorded at 17d50c4, whose digests equalled
those of a125035 (before the front existed) on the CPU that recorded those; rewrite it with
``python tests/test_fire_front.py`` on a checkout of the code to compare against."""


def _random_rule_run(key):
    seed, overrides = key
    env = FireTeamEnv(2, num_drones=2, seed=seed, **dict(overrides))
    assert env.scenario.spread == "random" and env.task.front is None
    try:
        return _episodes(env, seed)
    finally:
        env.close()


def _host_cpu() -> str:
    import llvmlite.binding

    return llvmlite.binding.get_host_cpu_name()


@pytest.mark.parametrize("index", range(len(RANDOM_RULE_KEYS)))
def test_the_random_rule_is_byte_identical_to_before(index):
    # Floating point differs between CPUs (numba and MuJoCo pick their vector instructions at
    # run time), so the bytes are compared on the recording CPU; elsewhere the trajectory
    # must match to a micrometre and the discrete events (lengths, fire counts) exactly.
    recorded = np.load(RANDOM_RULE_FILE)
    digest, fires, trajectory = _random_rule_run(RANDOM_RULE_KEYS[index])
    assert fires == recorded[f"k{index}_fires"].tolist()
    assert trajectory["lengths"].tolist() == recorded[f"k{index}_lengths"].tolist()
    np.testing.assert_allclose(trajectory["positions"], recorded[f"k{index}_positions"], rtol=0, atol=1e-6)
    np.testing.assert_allclose(trajectory["rewards"], recorded[f"k{index}_rewards"], rtol=0, atol=1e-6)
    if _host_cpu() == str(recorded["cpu"]):
        assert digest == str(recorded[f"k{index}_digest"])


def _record_random_rule() -> None:
    """Write ``RANDOM_RULE_FILE`` from this checkout's code on this CPU."""
    arrays = {"cpu": np.array(_host_cpu())}
    for index, key in enumerate(RANDOM_RULE_KEYS):
        digest, fires, trajectory = _random_rule_run(key)
        arrays[f"k{index}_digest"] = np.array(digest)
        arrays[f"k{index}_fires"] = np.array(fires)
        for name, values in trajectory.items():
            arrays[f"k{index}_{name}"] = values
    RANDOM_RULE_FILE.parent.mkdir(exist_ok=True)
    np.savez_compressed(RANDOM_RULE_FILE, **arrays)


def test_seeded_front_episodes_reproduce_exactly():
    """Scenario 7 as shipped (F450, wind drawn per episode, spotting on): same seed, same bytes."""
    first = _digest(FireTeamEnv(7, num_drones=2, seed=5), 5, steps=120)
    again = _digest(FireTeamEnv(7, num_drones=2, seed=5), 5, steps=120)
    other = _digest(FireTeamEnv(7, num_drones=2, seed=6), 6, steps=120)
    assert first == again and first != other


def test_scenario_7_draws_its_wind_and_the_drones_feel_it():
    env = FireTeamEnv(7, num_drones=2, seed=0)
    winds = []
    for seed in range(6):
        env.reset(seed=seed)
        wind = env.task.wind
        speed = float(np.hypot(*wind))
        assert 3.0 <= speed <= 6.0
        assert env.physics.dynamics.params.wind == pytest.approx((wind[0], wind[1], 0.0))
        ignition = np.array(env.task.front.ignitions[0][:2])
        assert (ignition - (10.0, 5.0)) @ wind < 0  # upwind of the centre
        winds.append(tuple(wind))
    assert len(set(winds)) == 6
    # The wind pushes: a hovering F450 that does not know it drifts downwind; the autopilot
    # that knows it (the scenario's default) feeds its drag forward and holds its place.
    for known, low, high in ((False, 0.2, 1.0), (True, -0.05, 0.05)):
        env = FireTeamEnv(
            7,
            num_drones=1,
            seed=0,
            wind_speed=5.0,
            wind_direction_deg=90.0,
            spawn_x=(6.0, 14.0),
            wind_known=known,
        )
        env.reset(seed=0)
        start = env.physics.drone_positions()[0].copy()
        for _ in range(10):
            env.step(np.zeros((1, 3)))
        drift = env.physics.drone_positions()[0] - start
        assert low < drift[1] < high and abs(drift[0]) < 0.05
        env.close()


def test_front_fields_are_checked_overrides():
    assert FireTeamEnv(1, spread="front").task.front is not None  # any layout can start a front
    with pytest.raises(ValueError, match="does nothing under spread='random'"):
        FireTeamEnv(2, fuel_model="GR4")
    with pytest.raises(ValueError, match="does nothing under spread='front'"):
        FireTeamEnv(7, spread_probability=0.1)
    with pytest.raises(ValueError, match="fuel_model must be one of"):
        FireTeamEnv(7, fuel_model="XX9")
    with pytest.raises(ValueError, match="wind_speed"):
        FireTeamEnv(7, wind_speed=[6.0, 3.0])
    with pytest.raises(ValueError, match="wind_speed"):
        FireTeamEnv(7, wind_speed=99.0)
    with pytest.raises(ValueError, match="one fire slot per 1 m cell"):
        FireTeamEnv(7, fire_pool_size=32)
    with pytest.raises(ValueError, match="dynamics_params 'wind'"):
        FireTeamEnv(7, dynamics_params={"wind": [1.0, 0.0, 0.0]})
    fixed = FireTeamEnv(7, wind_speed=[4.0, 4.0], wind_direction_deg=45)
    fixed.reset(seed=0)
    assert fixed.task.wind == pytest.approx(4.0 * np.array([math.sqrt(0.5), math.sqrt(0.5)]))


def test_front_watch_rules_and_eval_rows():
    from uavfire.evaluation import FRONT_STATISTICS, evaluate
    from uavfire.front import RECENT_STEPS, FrontWatch

    watch = FrontWatch(4)
    burning = np.array([True, True, False, False])
    watch.sensed(0, np.array([True, False, False, False]))
    watch.record(RECENT_STEPS, burning, 2.0)  # cell 0 seen 20 steps ago: still watched
    watch.record(RECENT_STEPS + 1, burning, 1.0)  # 21 steps ago: no longer
    watch.spotted(30, [2, 3])
    watch.sensed(34, np.array([False, False, True, False]))
    watch.record(35, np.array([True, True, True, False]), 0.5)  # spot 3 burnt out unseen
    metrics = watch.metrics()
    assert metrics["front_seen_share"] == pytest.approx((0.5 + 0.0 + 1 / 3) / 3)
    assert metrics["front_distance"] == pytest.approx((2.0 + 1.0 + 0.5) / 3)
    assert (metrics["spots"], metrics["spots_found"], metrics["spot_find_steps"]) == (2, 1, 4.0)
    summary, rows = evaluate(7, "orbit", episodes=2, overrides={"max_steps": 40}, progress=False)
    assert all(key in rows[0] for key in FRONT_STATISTICS)
    assert 0.0 <= summary["front_seen_share"]["mean"] <= 1.0
    _, plain = evaluate(1, "orbit", episodes=1, overrides={"max_steps": 5}, progress=False)
    assert not any(key in plain[0] for key in FRONT_STATISTICS)


def test_the_front_growth_figure(tmp_path):
    import imageio.v2 as iio

    from uavfire.viz.scenario_figures import write_front_growth

    path = write_front_growth(tmp_path / "front_growth.png", seed=0, steps=(0, 150, 300))
    picture = iio.imread(path)
    assert picture.shape[1] > picture.shape[0] and picture.std() > 10.0


def test_wind_known_must_be_true_or_false():
    with pytest.raises(ValueError, match="wind_known must be true or false"):
        FireTeamEnv(7, wind_known="yes")


if __name__ == "__main__":
    _record_random_rule()
