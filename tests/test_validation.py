"""Tests of reinforce_edu.validation: one rule, one message, one exception type per rule."""

from __future__ import annotations

import math

import numpy as np
import pytest

from reinforce_edu.validation import (
    check_choice,
    check_gamma,
    check_horizon,
    check_non_negative_int,
    check_positive_float,
    check_positive_int,
    check_unit_interval,
)


# ------------------------------------------------------------------ discount factor and [0, 1]
@pytest.mark.parametrize("value", [0, 0.0, 0.5, 1, 1.0, np.float64(0.9), "0.25", True])
def test_check_gamma_accepts_numbers_in_the_unit_interval(value):
    gamma = check_gamma(value)
    assert type(gamma) is float and gamma == float(value)


@pytest.mark.parametrize("value", [-0.1, 1.5, math.nan, math.inf])
def test_check_gamma_rejects_numbers_outside_the_unit_interval(value):
    with pytest.raises(ValueError, match=rf"gamma must lie in \[0, 1\], got {value}"):
        check_gamma(value)


@pytest.mark.parametrize("value", [None, "x", [0.5], object()])
def test_check_gamma_rejects_what_is_not_a_number(value):
    with pytest.raises(TypeError, match="gamma must be a number, got"):
        check_gamma(value)


def test_check_unit_interval_names_the_argument():
    assert check_unit_interval(0.3, "epsilon") == 0.3
    with pytest.raises(ValueError, match=r"epsilon must lie in \[0, 1\], got 2"):
        check_unit_interval(2, "epsilon")
    with pytest.raises(TypeError, match="slip must be a number, got 'a'"):
        check_unit_interval("a", "slip")
    with pytest.raises(ValueError, match=r"discount must lie in \[0, 1\]"):
        check_gamma(-1, "discount")


# ------------------------------------------------------------------ counts
@pytest.mark.parametrize("value", [1, 7, np.int64(3), np.int32(1)])
def test_check_positive_int_accepts_positive_integers(value):
    n = check_positive_int(value, "n")
    assert type(n) is int and n == int(value)


@pytest.mark.parametrize("value", [0, -3, np.int64(0)])
def test_check_positive_int_rejects_integers_below_one(value):
    with pytest.raises(ValueError, match=f"n must be a positive integer, got {value}"):
        check_positive_int(value, "n")


@pytest.mark.parametrize("value", [2.0, True, False, "3", None, np.float64(1.0)])
def test_check_positive_int_rejects_what_is_not_an_integer(value):
    with pytest.raises(TypeError, match="max_steps must be a positive integer, got"):
        check_positive_int(value, "max_steps")


def test_check_non_negative_int():
    assert check_non_negative_int(0, "steps") == 0 and type(check_non_negative_int(np.int64(4), "steps")) is int
    with pytest.raises(ValueError, match="steps must be non-negative, got -1"):
        check_non_negative_int(-1, "steps")
    for bad in (2.5, True, "1", None):
        with pytest.raises(TypeError, match="steps must be an integer, got"):
            check_non_negative_int(bad, "steps")


def test_check_horizon():
    assert check_horizon(None) is None
    assert check_horizon(0) == 0 and check_horizon(np.int64(5)) == 5
    with pytest.raises(ValueError, match="horizon must be non-negative, got -1"):
        check_horizon(-1)
    with pytest.raises(TypeError, match="horizon must be an integer or None, got 2.5"):
        check_horizon(2.5)
    with pytest.raises(TypeError, match="horizon must be an integer or None, got True"):
        check_horizon(True)
    with pytest.raises(ValueError, match="max_length must be non-negative, got -2"):
        check_horizon(-2, "max_length")


# ------------------------------------------------------------------ rates
def test_check_positive_float():
    assert check_positive_float(0.1, "learning_rate") == 0.1
    assert type(check_positive_float(2, "learning_rate")) is float
    with pytest.raises(ValueError, match="learning_rate must be positive, got 0.0"):
        check_positive_float(0, "learning_rate")
    with pytest.raises(ValueError, match="learning_rate must be positive, got -0.5"):
        check_positive_float(-0.5, "learning_rate")
    for bad in (math.inf, math.nan, -math.inf):
        with pytest.raises(ValueError, match="learning_rate must be finite, got"):
            check_positive_float(bad, "learning_rate")
    for bad in (None, "fast", True):
        with pytest.raises(TypeError, match="learning_rate must be a number, got"):
            check_positive_float(bad, "learning_rate")


# ------------------------------------------------------------------ choices
def test_check_choice():
    assert check_choice("loop", "backend", ("vector", "loop", "table")) == "loop"
    with pytest.raises(ValueError, match=r"unknown backend 'gpu'; valid backends are \('vector', 'loop', 'table'\)"):
        check_choice("gpu", "backend", ("vector", "loop", "table"))
    with pytest.raises(ValueError, match=r"unknown world \['figure1'\]; valid worlds are \['figure1', 'maze'\]"):
        check_choice(["figure1"], "world", ["figure1", "maze"])
    with pytest.raises(ValueError, match=r"unknown baseline \{\}; valid baselines are"):
        check_choice({}, "baseline", frozenset({"none", "mean"}))  # an unhashable value is in no set
