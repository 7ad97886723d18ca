"""``uavfire bench --peer``'s comparison with gym-pybullet-drones, without the peer and
without timing anything: the missing-peer path, the ratio arithmetic and the report text."""

from __future__ import annotations

import sys

import pytest

from uavfire import benchmark


@pytest.fixture
def no_peer(monkeypatch):
    """gym_pybullet_drones fails to import, whether or not it is installed here."""
    for name in ("gym_pybullet_drones", "gym_pybullet_drones.envs"):
        monkeypatch.setitem(sys.modules, name, None)


def test_missing_peer_returns_none_and_why(no_peer, monkeypatch):
    def no_env(*args, **kwargs):
        raise AssertionError("no env is built when the peer is missing")

    monkeypatch.setattr(benchmark, "_env", no_env)
    report, reason = benchmark.peer_real_time_factors()
    assert report is None
    assert reason.startswith("gym-pybullet-drones does not import here") and "ModuleNotFoundError" in reason
    assert "\n" not in reason


def test_missing_peer_section_says_so_in_one_line(no_peer):
    logged: list[str] = []
    section = benchmark.measure_peer(6, benchmark.QUICK, logged.append)
    assert set(section["peer"]) == {"name", "missing"}
    assert section["peer"]["name"] == benchmark.PEER_NAME
    assert logged == [f"peer not measured: {section['peer']['missing']}"]
    text = benchmark.format_report(section)
    assert [line for line in text.splitlines() if "peer" in line] == [
        f"  peer: not measured ({section['peer']['missing']})"
    ]


def test_peer_arguments_are_checked_before_anything_runs(no_peer):
    bad = ({"drones": ()}, {"drones": (0,)}, {"repeats": 0}, {"chunk_s": 0.0})
    for kwargs in (*bad, {"ctrl_hz": 0}, {"physics_hz": 2.5}):
        with pytest.raises(ValueError):
            benchmark.peer_real_time_factors(**kwargs)


def test_ratio_is_uavfire_over_peer_per_drone_count():
    ours = {"2": 500.0, "8": 270.0}
    peer = {"2": 6.25, "8": 1.8}
    assert benchmark.peer_ratios(ours, peer) == pytest.approx({"2": 80.0, "8": 150.0})
    assert benchmark.peer_ratios({"2": 30.0}, {"2": 2.0, "8": 1.0}) == {"2": 15.0}
    # Rounds (uavfire, peer): (400, 8) -> 50, (100, 1) -> 100, (300, 10) -> 30: median 50.
    assert benchmark.paired_ratio([400.0, 100.0, 300.0], [8.0, 1.0, 10.0]) == pytest.approx(50.0)
    with pytest.raises(ValueError):
        benchmark.paired_ratio([1.0, 2.0], [1.0])


def test_peer_commands_are_gentle_and_inside_the_action_space():
    import numpy as np
    from gymnasium import spaces

    low = np.array([[-1.0, -1.0, -1.0, 0.0]] * 8)
    space = spaces.Box(low=low, high=np.ones((8, 4)), dtype=np.float32)
    rng = np.random.default_rng(0)
    actions = np.stack([benchmark._peer_gentle(rng, space) for _ in range(200)])
    assert actions.shape == (200, 8, 4) and actions.dtype == np.float32
    assert all(space.contains(action) for action in actions)
    assert actions[..., 3].min() >= 0.0 and actions[..., 3].max() <= benchmark.PEER_GENTLE


def test_report_text_of_a_measured_peer():
    peer = {
        "name": "gym-pybullet-drones",
        "version": "2.1.0",
        "commit": None,
        "env": "VelocityAviary",
        "mode": "DIRECT",
        "drone_model": "cf2x",
        "physics": "pyb",
        "physics_hz": 240,
        "ctrl_hz": 240,
        "scenario": 6,
        "uavfire_control_period_s": 0.4,
        "repeats": 5,
        "chunk_s": 0.5,
        "rtf": {"2": 10.0, "8": 10.0},
        "uavfire_rtf": {"2": 500.0, "8": 150.0},
        "ratio": {"2": 50.0, "8": 15.0},
        "paired_ratio": {"2": 48.0, "8": 16.0},
        "goal": {"2": 15.0, "8": 20.0},
        "meets_goal": {"2": True, "8": False},
    }
    lines = benchmark.format_report({"peer": peer}).splitlines()
    assert any("VelocityAviary" in line and "240 Hz" in line for line in lines)
    rows = {line.split()[0]: line.split() for line in lines if line.strip()[:1].isdigit()}
    assert rows["2"][:5] == ["2", "500.0", "10.00", "50.0", "48.0"] and rows["2"][-1] == "met"
    assert rows["8"][-2:] == ["NOT", "met"]
