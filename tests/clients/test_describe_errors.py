"""The errors a person reads (``rg manipulate``, ``rg demo``): a success never prints as the
threshold it is below."""

from __future__ import annotations

from rg_stack.clients import describe_errors


def test_values_just_below_the_thresholds_do_not_print_as_them():
    text = describe_errors(0.0049996, 0.049996)  # both inside the tolerance (5 mm, eq. 5 < 0.05)
    assert "position 4.99 mm" in text and "orientation 0.04999 " in text, text


def test_exact_values_print_as_they_are():
    assert "position 0.14 mm" in describe_errors(0.00014, 0.04)  # 0.14 mm is 0.13999... in binary
    text = describe_errors(0.005, 0.05)
    assert "position 5.00 mm" in text and "orientation 0.05000 " in text, text
