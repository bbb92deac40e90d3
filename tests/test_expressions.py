"""Adams motion expressions: exact derivatives, breakpoints, profiles, and a closed grammar."""
import numpy as np
import pytest

from mastsway.errors import MastswayInputError
from mastsway.physics.adams import step5_rates
from mastsway.physics.expressions import Expression
from mastsway.physics.profiles import Profile


def test_step5_matches_the_adams_function_and_its_derivatives():
    e = Expression.parse("STEP5(time, 1, 2, 3, 7)")
    t = np.linspace(0.0, 4.0, 97)
    v, r, a = e.evaluate(t)
    ref = np.array([step5_rates(ti, 1.0, 2.0, 3.0, 7.0) for ti in t])
    assert np.allclose(v, ref[:, 0], atol=1e-12)
    assert np.allclose(r, ref[:, 1], atol=1e-12)
    assert np.allclose(a, ref[:, 2], atol=1e-12)


def test_forward_mode_derivatives_of_products_and_quotients_match_finite_differences():
    e = Expression.parse("STEP5(time, 1, 0, 3, 2) * STEP(time, 2, 1, 4, 3) / (2 + STEP5(time, 0, 0, 5, k))",
                         constants={"k": 1.5})
    t = np.array([1.3, 2.2, 2.7, 3.5, 4.4])
    h = 1e-4
    v, r, a = e.evaluate(t)
    vp, vm = e.evaluate(t + h)[0], e.evaluate(t - h)[0]
    rp, rm = e.evaluate(t + h)[1], e.evaluate(t - h)[1]
    assert np.allclose(r, (vp - vm) / (2 * h), rtol=1e-6, atol=1e-9)
    assert np.allclose(a, (rp - rm) / (2 * h), rtol=1e-6, atol=1e-8)
    assert np.allclose(a, (vp - 2 * v + vm) / h ** 2, rtol=1e-4, atol=1e-6)


def test_constants_unary_minus_and_parentheses():
    e = Expression.parse("-(a + 2) * time / b + +1", constants={"a": 1.0, "b": 4.0})
    v, r, a = e.evaluate([0.0, 2.0])
    assert v.tolist() == [1.0, -0.5] and r.tolist() == [-0.75, -0.75] and a.tolist() == [0.0, 0.0]
    assert Expression.parse("2 * (3 - 1)").is_constant
    assert Expression.parse("step5(TIME, 0, 0, 1, 1)").evaluate(1.0)[0][0] == 1.0   # Adams is case-blind


def test_breakpoints_are_the_step_ends_with_constant_arguments_folded():
    e = Expression.parse("STEP5(time, t0, 0, t0 + d, 1) - STEP(time, 2 * t0, 0, 9, 1) + STEP5(time, 1, 0, 2, 3)",
                         constants={"t0": 2.0, "d": 1.5})
    assert e.breakpoints.tolist() == [1.0, 2.0, 3.5, 4.0, 9.0]


def test_profile_is_exact_for_sums_of_steps_including_the_acceleration_jumps_of_step():
    e = Expression.parse("STEP5(time, 8, 0, 9.5, 500) - 2 * STEP(time, 2, 0, 3, 3) / 4 + STEP(time, 2.5, 0, 9, 7)")
    prof = e.to_profile(20.0)
    assert prof.breaks.tolist() == [0.0, 2.0, 2.5, 3.0, 8.0, 9.0, 9.5, 20.0]   # no subdivision was needed
    t = np.random.default_rng(3).uniform(0.0, 20.0, 500)
    for got, want in zip(prof.evaluate(t), e.evaluate(t)):
        assert np.abs(got - want).max() < 1e-9
    # STEP's acceleration jumps at its ends: the profile has the right-hand limits there
    assert prof.evaluate(2.0)[2][0] == pytest.approx(e.evaluate(2.0, side=+1)[2][0]) != e.evaluate(2.0, side=-1)[2][0]


def test_profile_of_a_product_is_refined_to_the_tolerance():
    e = Expression.parse("STEP5(time, 1, 0, 3, 1) * STEP5(time, 2, 0, 5, 2)")
    prof = e.to_profile(6.0)
    assert prof.breaks.size > 5
    t = np.linspace(0.0, 5.999, 3001)
    assert np.abs(prof.evaluate(t)[0] - e.evaluate(t)[0]).max() < 1e-8
    assert np.abs(prof.evaluate(t)[2] - e.evaluate(t)[2]).max() < 1e-4


def test_polynomial_in_time_is_one_exact_piece():
    e = Expression.parse("0.5 * a * time * time", constants={"a": 3.0})
    prof = e.to_profile(10.0)
    t = np.linspace(0.01, 9.99, 50)          # a Profile holds at and outside its ends
    assert prof.breaks.size == 2
    assert np.allclose(prof.evaluate(t)[1], 3.0 * t) and np.allclose(prof.evaluate(t)[2], 3.0)
    assert Expression.parse("4").to_profile(10.0).evaluate(5.0)[0][0] == 4.0


@pytest.mark.parametrize("text, fragment", [
    ("SIN(time)", "unknown function 'SIN' (known: STEP, STEP5)"),
    ("speed * time", "unknown name 'speed'"),
    ("time ** 2", "operator Pow is not allowed"),
    ("__import__('os').system('echo no')", "unknown function"),
    ("time.real", "'time.real' is not allowed"),
    ("time > 2", "is not allowed"),
    ("STEP5(2 * time, 1, 0, 2, 1)", "first argument of STEP5 must be time"),
    ("STEP5(time, 1, 0, time, 1)", "must not depend on time"),
    ("STEP5(time, 3, 0, 1, 1)", "needs x0 < x1"),
    ("STEP(time, 1, 0, 2)", "STEP takes 5 arguments"),
    ("1 / (2 - 2)", "not finite"),
    ("STEP5(time, 1, 0, 2, 1", "cannot parse"),
    ("'text'", "is not a number"),
    ("", "expected an expression"),
])
def test_bad_expressions_name_the_field(text, fragment):
    with pytest.raises(MastswayInputError) as err:
        Expression.parse(text, "reach.toml: base.x")
    msg = str(err.value)
    assert msg.startswith(f"reach.toml: base.x = {text!r}: ") and fragment in msg and "\n" not in msg


def test_expression_profiles_agree_with_the_profile_makers():
    """Two independent routes to STEP5 and STEP: the expression and Profile.step5/step."""
    t = np.linspace(0.0, 6.0, 241) + 0.01    # off the breakpoints, where one-sided limits differ
    for text, prof in (("STEP5(time, 1, 2, 4, -3)", Profile.step5(1, 2, 4, -3)),
                       ("STEP(time, 1, 2, 4, -3)", Profile.step(1, 2, 4, -3))):
        mine = Expression.parse(text).to_profile(6.0)
        for a, b in zip(mine.evaluate(t[:-1]), prof.evaluate(t[:-1])):
            assert np.allclose(a, b, atol=1e-10)
