"""The package's argument checks: one wording, bools and strings are not numbers, NaN is not finite."""

from __future__ import annotations

import numpy as np
import pytest

from posture_gym import _checks


@pytest.mark.parametrize("value", [1, 1.5, np.float32(2.0), np.int64(3)])
def test_numbers_pass_as_floats(value):
    assert _checks.real("x", value) == float(value) and isinstance(_checks.real("x", value), float)


@pytest.mark.parametrize("value", [True, np.bool_(False), "1", None, [1.0], np.array(1.0)])
def test_bools_strings_and_arrays_are_not_numbers(value):
    with pytest.raises(ValueError, match=r"^x must be a number, got "):
        _checks.real("x", value)


@pytest.mark.parametrize(
    ("kwargs", "value", "message"),
    [
        ({}, float("nan"), "x must be a finite number, got nan"),
        ({"minimum": 0.0}, -1, "x must be a finite number >= 0, got -1"),
        ({"minimum": 0.0, "strict": True}, 0.0, "x must be a finite number > 0, got 0.0"),
        ({"maximum": 3.0}, 4, "x must be a finite number <= 3, got 4"),
        ({"minimum": 1.0, "maximum": 3.0}, 4, "x must be a finite number >= 1 and <= 3, got 4"),
    ],
)
def test_finite_names_the_bound_it_missed(kwargs, value, message):
    with pytest.raises(ValueError, match=f"^{message}$"):
        _checks.finite("x", value, **kwargs)


def test_positive_integer_flag_and_choice():
    assert _checks.positive("dt", 0.01) == 0.01 and _checks.positive("w", 0, allow_zero=True) == 0.0
    with pytest.raises(ValueError, match="dt must be a finite number > 0, got 0"):
        _checks.positive("dt", 0)
    assert _checks.integer("n", np.int32(4), minimum=1) == 4
    for bad in (True, 1.0, 0, "3"):
        with pytest.raises(ValueError, match="n must be an integer >= 1"):
            _checks.integer("n", bad, minimum=1)
    with pytest.raises(ValueError, match="n must be an integer >= 0 and <= 3, got 4"):
        _checks.integer("n", 4, minimum=0, maximum=3)
    assert _checks.flag("f", np.bool_(True)) is True
    with pytest.raises(ValueError, match="f must be True or False, got 1"):
        _checks.flag("f", 1)
    assert _checks.choice("loop", "open", ("closed", "open")) == "open"
    with pytest.raises(ValueError, match=r"loop must be one of \('closed', 'open'\), got 'sideways'"):
        _checks.choice("loop", "sideways", ("closed", "open"))


def test_vectors_broadcast_a_scalar_and_refuse_the_wrong_length():
    np.testing.assert_array_equal(_checks.vector("m", 2.0, 3), [2.0, 2.0, 2.0])
    with pytest.raises(ValueError, match="m must be a scalar or have 3 entries"):
        _checks.vector("m", [1.0, 2.0], 3)
    with pytest.raises(ValueError, match="m must be positive"):
        _checks.vector("m", [1.0, 0.0, 1.0], 3, positive=True)
    with pytest.raises(ValueError, match="m must be real numbers"):
        _checks.real_array("m", [True, False])


def test_articles_follow_how_a_number_is_spoken():
    from posture_gym._checks import article

    assert [
        article(w) for w in ("8-link robot", "11-link robot", "18-link robot", "4-link robot", "1-link")
    ] == [
        "an 8-link robot",
        "an 11-link robot",
        "an 18-link robot",
        "a 4-link robot",
        "a 1-link",
    ]
