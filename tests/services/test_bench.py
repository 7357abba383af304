"""The benchmarks' floors measure what they say (`grasp-hal bench loop|lockstep`).

These check the measurements, not the speeds: a figure depends on the machine
and its load, so no test here asserts one."""

from __future__ import annotations

import pytest

from grasp_hal.services.bench import bench_lockstep, run_in_process, run_pingpong


def test_back_to_back_pingpong_between_two_processes() -> None:
    floor = run_pingpong(0.0, 1.0)
    assert "error" not in floor, floor
    assert floor["rate_hz"] == "back to back"
    assert floor["lost"] == 0
    # back to back, a second of exchanges is hundreds of round trips, not one per period
    assert floor["exchanges"] > 100
    rtt = floor["rtt_us"]
    assert 0 < rtt["p50"] <= rtt["p99"] <= rtt["max"]


def test_in_process_floor_times_the_physics_inside_the_drivers_side() -> None:
    alone = run_in_process("hammer", 1, primitive="launch")
    assert alone["success"], alone
    assert alone["ticks"] > 100
    assert alone["simulated_s"] == pytest.approx(alone["ticks"] * alone["control_period_s"], rel=0.01)
    # mj_step runs in the driver's side of the tick and is not all of it
    assert 0 < alone["physics_us_per_tick"] < alone["driver_us_per_tick"]
    assert alone["controller_us_per_tick"] > 0
    # the module's mujoco is given back
    import mujoco

    from grasp_hal.sim_driver import driver as sim_driver_module

    assert sim_driver_module.mujoco is mujoco


@pytest.mark.slow
def test_bench_lockstep_reports_the_service_beside_its_floors() -> None:
    out = bench_lockstep("hammer", 1, pingpong_seconds=2.0)
    lock, alone, bounds = out["lockstep"], out["in_process"], out["bounds_sim_s_per_wall_s"]
    assert lock["success"] and alone["success"]
    assert lock["sim_s_per_wall_s"] > 0
    # the transport only adds work: the same trial through the processes is not faster
    assert lock["sim_s_per_wall_s"] < alone["sim_s_per_wall_s"]
    assert bounds["physics_and_round_trip_only"] > bounds["python_and_round_trip"]
