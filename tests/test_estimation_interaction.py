"""The push decision (``safewalk.estimation.interaction.push_decision``): force, uncertainty."""

import pytest

from safewalk.estimation.interaction import push_decision, slide_force
from safewalk.estimation.mass import MassEstimate
from safewalk.estimation.online import BEST_ESTIMATOR, BoxEstimates
from safewalk.geometry import GRAVITY


def _estimates(mass_kg, std_kg):
    return BoxEstimates({BEST_ESTIMATOR: MassEstimate(mass_kg, std_kg, 50, None,
                                                      BEST_ESTIMATOR)})


def test_slide_force_is_mu_m_g_with_its_uncertainty():
    force, std = slide_force(0.5, _estimates(8.0, 1.0))
    assert force == pytest.approx(0.5 * 8.0 * GRAVITY)
    assert std == pytest.approx(0.5 * 1.0 * GRAVITY)
    assert slide_force(0.5, None) == (None, None)
    assert slide_force(0.5, _estimates(None, None)) == (None, None)


@pytest.mark.parametrize(("mass", "std", "sigmas", "push"), [
    (8.0, 0.1, 1.0, True),     # 39.2 + 0.5 N ≤ 40 N
    (8.0, 1.0, 1.0, False),    # 39.2 + 4.9 N > 40 N
    (8.0, 1.0, 0.0, True),     # on the estimate alone
    (9.0, 0.0, 0.0, False),    # 44.1 N beyond
    (8.0, None, 1.0, False),   # no uncertainty: held when z > 0
    (8.0, None, 0.0, True),
    (None, None, 0.0, False),  # unknown mass: never pushed
])
def test_a_box_is_pushed_only_within_the_capability_and_its_uncertainty(mass, std, sigmas,
                                                                        push):
    decision = push_decision(0.5, _estimates(mass, std), 40.0, sigmas)
    assert decision.push is push and decision.capability_n == 40.0
