"""bodycast.freshness: the one rule for repeats, gaps and restarts."""
from hypothesis import given, strategies as st

from bodycast.freshness import NEW, REPEAT, RESTART, judge


def test_the_first_message_is_new():
    assert judge(5, 100, None, None).kind == NEW


def test_ahead_is_new_with_the_gap():
    assert judge(6, 200, 5, 100) == (NEW, 0)
    assert judge(9, 200, 5, 100) == (NEW, 3)


def test_same_or_behind_and_stamped_no_later_is_a_repeat():
    assert judge(5, 100, 5, 100).kind == REPEAT  # a latched re-send
    assert judge(4, 90, 5, 100).kind == REPEAT  # the late copy of an older message


def test_same_or_behind_but_stamped_later_is_a_restart():
    assert judge(1, 500, 5, 100).kind == RESTART
    assert judge(5, 101, 5, 100).kind == RESTART


def test_a_wrapping_counter_judges_across_the_wrap():
    assert judge(2, 200, 8190, 100, modulus=8192) == (NEW, 3)
    assert judge(8190, 90, 2, 100, modulus=8192).kind == REPEAT
    assert judge(8190, 900, 2, 100, modulus=8192).kind == RESTART


def test_past_the_window_a_wrapped_counter_is_new():
    assert judge(100, 90, 200, 100, modulus=8192, window=64).kind == NEW
    assert judge(150, 90, 200, 100, modulus=8192, window=64).kind == REPEAT


@given(st.integers(0, 8191), st.integers(1, 4000), st.integers(0, 10**9))
def test_every_step_ahead_is_new_and_stepping_back_is_a_repeat(last, step, stamp):
    seq = (last + step) % 8192
    assert judge(seq, stamp + 1, last, stamp, modulus=8192) == (NEW, step - 1)
    assert judge(last, stamp, seq, stamp + 1, modulus=8192).kind == REPEAT
