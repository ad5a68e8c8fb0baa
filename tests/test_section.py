"""Tests of vservo.experiments.section: Section's number and vector accessors, with ranges."""

from __future__ import annotations

import re

import numpy as np
import pytest

from vservo.experiments.section import ConfigError, Range, Section

HUGE = 9 * 10**400  # no float holds it: float(HUGE) raises OverflowError
RATE = Range(1.0, 1e5, "Hz")


def section(**data) -> Section:
    return Section(data, "sim", "f.yaml")


def test_a_range_reads_as_its_bounds_and_unit() -> None:
    assert str(RATE) == "[1, 100000] Hz"
    assert str(Range(1e-6, 0.1, "s")) == "[1e-06, 0.1] s"
    assert all(value in RATE for value in (1.0, 1e5, 250.0))  # both bounds included
    assert 0.999 not in RATE and 1e9 not in RATE and float("nan") not in RATE


def test_an_integer_no_float_holds_is_a_config_error_naming_the_key() -> None:
    with pytest.raises(ConfigError, match=r"^f\.yaml: sim\.rate: must be finite, got an integer "
                       r"of 401 digits$"):  # fmt: skip
        section(rate=HUGE).number("rate")
    with pytest.raises(ConfigError, match=r"^f\.yaml: sim\.q0: expected a list of numbers, got"):
        section(q0=[0, HUGE, 0]).vector("q0", 3)
    with pytest.raises(ConfigError, match=r"sim\.rate: must be finite, got an integer"):
        section(rate=-HUGE).number("rate", within=RATE)


@pytest.mark.parametrize("value", [1e-300, 0.5, 1e9, 5e-324])
def test_a_number_outside_its_range_is_refused_with_the_range(value: float) -> None:
    with pytest.raises(
        ConfigError,
        match=rf"^f\.yaml: sim\.rate: must be in \[1, 100000\] Hz, got {re.escape(f'{value:g}')}$",
    ):
        section(rate=value).number("rate", positive=True, within=RATE)


def test_a_number_inside_its_range_or_its_default_is_read() -> None:
    assert section(rate=1).number("rate", within=RATE) == 1.0
    assert section(rate=1e5).number("rate", within=RATE) == 1e5
    assert section().number("rate", default=4000.0, within=RATE) == 4000.0
    with pytest.raises(ConfigError, match="must be in"):  # a default is checked as well
        section().number("rate", default=0.5, within=RATE)


def test_every_entry_of_a_vector_is_checked_against_the_range() -> None:
    focal = Range(1.0, 1e6, "px")
    np.testing.assert_array_equal(
        section(focal=[581.816, 600]).vector("focal", 2, within=focal), [581.816, 600.0]
    )
    with pytest.raises(
        ConfigError, match=r"sim\.focal: each must be in \[1, 1e\+06\] px, got \[600\.0, 1e-300\]"
    ):
        section(focal=[600.0, 1e-300]).vector("focal", 2, within=focal)
