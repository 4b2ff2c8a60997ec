"""Root finding and minimisation of the simulator's hot path (no scipy)."""

import math

import pytest

from drill_sim.simulate.roots import brent_root, golden_min


@pytest.mark.parametrize("f,a,b,root", [
    (lambda x: x ** 3 - 2 * x - 5, 2.0, 3.0, 2.0945514815423265),
    (lambda x: math.cos(x) - x, 0.0, 1.0, 0.7390851332151607),
    (lambda x: math.exp(x) - 1e-6, -20.0, 0.0, math.log(1e-6)),
])
def test_brent_finds_the_root_to_the_tolerance(f, a, b, root):
    assert brent_root(f, a, b, xtol=1e-13) == pytest.approx(root, abs=1e-12)


def test_brent_needs_a_sign_change():
    with pytest.raises(ValueError, match="no sign change"):
        brent_root(lambda x: x * x + 1, -1.0, 1.0)


def test_golden_section_finds_the_minimum():
    x, fx = golden_min(lambda x: (x - 0.3) ** 2 + 2.0, -1.0, 2.0, xtol=1e-10)
    # near a minimum f is flat: x is found to about sqrt(machine eps), f(x) to eps
    assert x == pytest.approx(0.3, abs=1e-7) and fx == pytest.approx(2.0, rel=1e-15)
