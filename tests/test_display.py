"""linexport.display: no digit below a result's error bound (closed-form cases of the rule)."""

import math

import pytest

import linexport as lx
from linexport.display import decimals


@pytest.mark.parametrize("value, bound, expected", [
    (1.5455218, 2e-5, 4),      # unit 1e-4 >= 2e-5 > 1e-5
    (1.5455218, 1e-5, 5),      # unit 1e-5 = the bound: allowed
    (1.5455218, 1e-13, 5),     # six significant digits
    (0.2349832, 1e-13, 6),
    (31.392, 3e-9, 4),
    (6.46, 3.6e3, -4),         # to tens of thousands (unit 1e4 >= 3.6e3): the value is 0 within its bound
])
def test_decimals_follow_the_bound_and_the_significant_digits(value, bound, expected):
    assert decimals(value, bound) == expected
    assert 10.0 ** -expected >= bound or expected == 5 - math.floor(math.log10(abs(value)))


def test_a_part_inside_its_bound_is_zero_and_signs_are_kept():
    assert lx.format_eigenvalue(2.26418e-08 - 1.5455218j, 2e-5) == "+0.0000-1.5455i"
    assert lx.format_eigenvalue(-2.8e-09 + 1.5455218j, 2e-5) == "+0.0000+1.5455i"   # never "-0.0000"
    assert lx.format_eigenvalue(-3.43103j, 1e-14) == "+0.00000-3.43103i"
    assert lx.format_eigenvalue(-0.2349832 - 1.5275544j, 1e-13) == "-0.234983-1.52755i"
    assert lx.format_value(-4.2, None) == "-4.20000" and lx.format_value(0.0, 1e-3) == "0.000" and lx.format_value(4.2, 0.05) == "4.2"


def test_an_unbounded_eigenvalue_shows_three_digits_of_its_size():
    assert lx.format_eigenvalue(-1e-7 - 22.40541j, math.inf) == "+0.0-22.4i"
    assert lx.format_eigenvalue(3.0 + 4.0j, math.nan) == "+3.00+4.00i"


def test_two_machines_within_the_bound_print_within_one_unit():
    """Two results within b of the truth print to decimals unit u >= b: they differ by < 2u before rounding,
    so by at most two units after it, and by one where 2b <= u (the README comparison allows one unit)."""
    truth, b = 1.54552180, 2e-5
    for x, y in ((truth - b / 2, truth + b / 2), (truth - 0.9 * b, truth + 0.9 * b)):
        d = decimals(x, b)
        assert abs(float(lx.format_value(x, b)) - float(lx.format_value(y, b))) <= 10.0 ** -d * (1 + 1e-9)


def test_the_module_examples():
    import doctest

    from linexport import display

    assert doctest.testmod(display).failed == 0
