from __future__ import annotations

import pytest

from agent_runtime.metrics import error_persistence


def test_error_persistence_hand_computed():
    outcomes = [
        [True, False, True, True, True],  # one single error, recovered at t+1
        [False, False, True, False, True],  # a cascade of 2, then a single error
        [True, True, True, True, False],  # terminal error, not recovered
        [],
    ]
    m = error_persistence(outcomes)
    assert m["total_errors"] == 5
    assert m["total_streaks"] == 4
    assert m["avg_streak_length"] == pytest.approx(5 / 4)
    # recovered: ep0 t1 (t2 ok); ep1 t0 (t2 ok), t1 (t2 ok), t3 (t4 ok); ep2 t4 none
    assert m["recovery_rate"] == pytest.approx(100 * 4 / 5)
    # terminal: ep0 t=1 < 4; ep1 t=3 < 4; ep2 t=4 >= 4 -> 1 of 5
    assert m["terminal_error_rate"] == pytest.approx(20.0)
    assert m["total_cascades"] == 1 and m["avg_cascade_length"] == 2.0
    assert m["step_success_rate"] == pytest.approx(100 * 10 / 15)
    assert m["avg_failures_per_episode"] == pytest.approx(5 / 4)


def test_error_persistence_no_errors():
    m = error_persistence([[True, True]])
    assert m["total_errors"] == 0 and m["recovery_rate"] == 0.0 and m["avg_streak_length"] == 0.0
