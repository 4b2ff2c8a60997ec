"""Figure 5.15: the Hopf curves in (u, added mass) bounding the unstable equilibria."""

import numpy as np
import pytest

from drill_sim.bifurcation.stability_map import stability_map
from drill_sim.equilibria.branches import BranchError


@pytest.fixture(scope="module")
def smap(full_params):
    return stability_map(full_params, "added_mass", (0.0, 2.0), (0.0, 5.0), n_values=5,
                         n_u=101, n_samples=300)


def test_unstable_region_is_bounded_by_the_hopf_points(smap):
    by_mass = {}
    for m, u, _ in smap.hopf:
        by_mass.setdefault(m, []).append(u)
    for i, m in enumerate(smap.values):
        lo, hi = sorted(by_mass[m])[:2]
        row = smap.unstable[i]
        assert row[(smap.u > lo + 0.03) & (smap.u < hi - 0.03)].all()
        assert not row[(smap.u < lo - 0.03) | (smap.u > hi + 0.03)].any()


def test_more_unbalance_shrinks_the_unstable_region(smap):
    """Section 5.2.3: with added mass the first Hopf point moves up, the second down."""
    first = [min(u for m, u, _ in smap.hopf if m == v) for v in smap.values]
    second = [sorted(u for m, u, _ in smap.hopf if m == v)[1] for v in smap.values]
    assert np.all(np.diff(first) > 0) and np.all(np.diff(second) < 0)
    assert smap.unstable[-1].sum() <= smap.unstable[0].sum()
    d = smap.to_dict()
    assert d["name"] == "added_mass" and len(d["unstable"]) == 5


def test_bad_map_parameter(full_params):
    with pytest.raises(BranchError, match="unknown continuation parameter 'mass'"):
        stability_map(full_params, "mass", (0.0, 1.0), (0.0, 5.0))
