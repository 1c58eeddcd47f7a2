"""A timed goal narrower than twice the required robustness: a reasoned TimingError, not an OverflowError.

``F[0,60] a`` on a 0.04 m wide region made the proven earliest-arrival bound infinite (no point
lies 0.05 m deep) and ``math.ceil(inf)`` raised OverflowError in ``choose_route``.
"""

from __future__ import annotations

import numpy as np
import pytest

from tlnav_lib.errors import TimingError
from tlnav_lib.logic.timed import DEFAULT_MIN_ROBUSTNESS
from tlnav_lib.pipeline import run

from oracles import make_scenario


@pytest.mark.parametrize("width", [0.04, 2 * DEFAULT_MIN_ROBUSTNESS - 1e-3])
def test_a_timed_goal_too_small_for_the_required_robustness_is_a_timing_error_naming_it(width):
    occ = np.zeros((20, 20), bool)
    occ[0, :] = occ[-1, :] = occ[:, 0] = occ[:, -1] = True
    x0, y0 = 10.48, 5.48
    s = make_scenario(occ, (2.5, 2.5), {"a": (x0, x0 + width, y0, y0 + width)}, "F[0,60] a", rho_min=0.5,
                      inflate=0.5, dt=1.0, u_max=1.0, v_max=2.0)
    with pytest.raises(TimingError, match=rf"region a is {width:g} m x {width:g} m, so no point lies "
                                          rf"{DEFAULT_MIN_ROBUSTNESS:g} m deep in it"):
        run(s, spec="F[0,60] a")
