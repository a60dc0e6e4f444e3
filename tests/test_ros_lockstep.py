"""Lockstep time for the simulated robot: whole steps, sensors on their own periods."""

from selfnav.ros.sim_node import Due, StepClock


def test_steps_are_whole_nanoseconds():
    clock = StepClock(5.0)
    for _ in range(16):
        clock.step()
    assert clock.now_ns == 3_200_000_000 and clock.now() == 3.2


def test_each_sensor_is_due_on_its_own_period():
    due = Due({"scan": 5.0, "imu": 10.0, "odom": 2.0})
    seen = {name: [] for name in ("scan", "imu", "odom")}
    for k in range(11):  # 0 .. 1.0 s in 0.1 s steps
        for name in due.take(k * 100_000_000):
            seen[name].append(k)
    assert seen == {"scan": [0, 2, 4, 6, 8, 10], "imu": list(range(11)), "odom": [0, 5, 10]}


def test_a_sensor_slower_than_the_steps_skips_what_it_missed():
    due = Due({"scan": 10.0})
    assert due.take(0) == {"scan"}
    assert due.take(350_000_000) == {"scan"}  # 0.35 s: once, not three times
    assert due.take(380_000_000) == set()
    assert due.take(400_000_000) == {"scan"}
