"""Instances follow the premise: a grid or random-instance check samples the whole premise.

Theorem 8's reward and score steps are decided on instances where the premise is sampled in
full, endpoints included: r_t = r_max u_t with u_t in [-1, 1] and e_t = G^2 w_t with w_t in [0, 1],
r_max and G^2 on both sides of 1.  So a broken step -- r_max^2 replaced by r_max, or G^2 dropped --
is refuted instead of holding on instances that never reach |r_t| = r_max or e_t = G^2 > 1.
"""

from __future__ import annotations

import pytest
import sympy as sp

from proofs_check import theorem8
from proofs_check.notation import G2, r_max, x
from proofs_check.primitives import prove_inequality
from proofs_check.sites import Plan, use_plan


def _mutated(check, value, slot="greater"):
    """Run ``check`` with the printed ``slot`` of its first decision replaced by ``value``."""
    with use_plan(Plan(target=0, slot=slot, value=value)) as plan:
        out = check()
    assert plan.applied
    return out


@pytest.mark.parametrize("n", [3, 4])
def test_the_reward_premise_is_sampled_in_full_with_both_endpoints_and_r_max_on_both_sides_of_1(n):
    dom = theorem8._r_bound_domain(n)
    points = list(dom.grid(6))
    rs = [sp.Float(str(pt[r_max])) * sp.Float(str(pt[theorem8._U[0]])) for pt in points]
    assert min(pt[r_max] for pt in points) < 1 < max(pt[r_max] for pt in points)
    assert {-1, 1} <= {int(pt[theorem8._U[0]]) for pt in points if abs(pt[theorem8._U[0]]) == 1}
    assert max(abs(r) for r in rs) > 1  # |r_t| reaches beyond 1 when r_max does


def test_eq33_reward_step_with_r_max_for_r_max_squared_is_refuted():
    assert theorem8.part1_r_max().status == "holds"
    out = _mutated(theorem8.part1_r_max, 4 * r_max)
    assert out.status == "refuted", out.detail


def test_eq37_reward_step_with_r_max_for_r_max_squared_is_refuted():
    out = _mutated(theorem8.part2_r_max, 9 * r_max)
    assert out.status == "refuted", out.detail


def test_eq33_score_step_without_g2_is_refuted():
    assert theorem8.part1_assumption5().status == "holds"
    out = _mutated(theorem8.part1_assumption5, sp.Integer(6))  # G^2 sum_(t<=2) (t+1) without G^2
    assert out.status == "refuted", out.detail


def test_eq39_score_step_without_g2_is_refuted():
    assert theorem8.part3_line8().status == "holds"
    out = _mutated(theorem8.part3_line8, sum(x**t * (t + 1) for t in range(3)))
    assert out.status == "refuted", out.detail


def test_the_score_premise_reaches_e_t_equal_to_g2_above_1():
    # at e_t = G^2 = 4 the unbroken bound is tight, the broken one (G^2 dropped) fails
    lhs = sum(theorem8._E[:3])
    assert prove_inequality(lhs, 3 * G2, theorem8._e_bound_domain(3)).holds is True
    assert prove_inequality(lhs, sp.Integer(3), theorem8._e_bound_domain(3)).holds is False
