"""``drake-vio bench``'s pieces that run fast: the kernel timings and the
--against guard (the loops themselves are timed by the command, not in
tests)."""

import math

import pytest

from drake_vio.bench import (
    REALISTIC_RATES,
    against,
    estimator_costs,
    kernel_costs,
)


def test_kernel_costs_time_every_formula_pair():
    costs = kernel_costs(calls=3)
    assert set(costs) == {"controller_flow", "controller_jump_test",
                          "observer_flow", "observer_jump_test"}
    for entry in costs.values():
        for key in ("reference_us", "kernel_us", "reference_over_kernel"):
            assert math.isfinite(entry[key]) and entry[key] > 0


def test_estimator_costs_add_up_to_the_per_second_budget():
    costs = estimator_costs(calls=3)
    assert set(costs) == {"hybrid", "invariant_ekf", "invariant_ekf_bias"}
    ekf = costs["invariant_ekf"]
    rates = REALISTIC_RATES
    assert ekf["per_simulated_s_ms"] == pytest.approx(1e-3 * (
        rates["imu"] * ekf["propagate_us"] + rates["frames"]
        * ekf["update_us"] + rates["steps"] * ekf["carry_us"]))
    for entry in costs.values():
        assert all(math.isfinite(v) and v > 0 for v in entry.values())


def test_against_needs_a_checkout(tmp_path):
    with pytest.raises(ValueError, match="has no drake_vio package"):
        against(tmp_path, repeat=1)
