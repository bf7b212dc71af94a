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


def test_streak_lengths_and_recovery_within():
    from agent_runtime.metrics import recovery_within, streak_lengths

    outcomes = [[False, False, False, True], [True, False], [False, True, False, False, True], []]
    assert streak_lengths(outcomes) == {1: 2, 2: 1, 3: 1}
    # failed actions and the distance to the next success: 3,2,1 | none | 1, 2,1
    r = recovery_within(outcomes, max_k=3)
    assert r[1] == pytest.approx(100 * 3 / 7)
    assert r[2] == pytest.approx(100 * 5 / 7)
    assert r[3] == pytest.approx(100 * 6 / 7)
    assert recovery_within([[True]]) == {1: 0.0, 2: 0.0, 3: 0.0, 4: 0.0, 5: 0.0}


def test_error_persistence_streak_at_start_and_end_and_singletons():
    m = error_persistence([[False], [False, True], [True, False], [False, False]])
    assert m["total_errors"] == 5 and m["total_streaks"] == 4
    assert m["total_cascades"] == 1 and m["avg_cascade_length"] == 2.0
    # only [False, True]'s error recovers
    assert m["recovery_rate"] == pytest.approx(20.0)
    # t >= 0.8 T: [F] 0>=0.8 no; [F,T] 0>=1.6 no; [T,F] 1>=1.6 no; [F,F] 0,1>=1.6 no
    assert m["terminal_error_rate"] == 0.0
    assert m["step_success_rate"] == pytest.approx(100 * 2 / 7)
