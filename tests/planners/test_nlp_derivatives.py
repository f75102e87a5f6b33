"""The optimal NLP's constraint Jacobian and Lagrangian Hessian, assembled from the per-point
kernels' symbolic derivatives (planners/_nlp_derivatives.py), against CasADi's own automatic
differentiation of the same NLP, at random points, for every kind of row the NLP can hold:
the three objectives, a per-freedom Delta, static forces (a kernel with two differentiated
inputs), joint angles and leg clearances."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

import hybrid_opt as ho
import hybrid_opt.planners._nlp_derivatives as nd
from conftest import PROBLEMS
from hybrid_opt.paths import sample_u
from hybrid_opt.planners import _optimal_nlp as on


def _structure(problem, objective="smooth", per_freedom=False, **rows) -> on.Structure:
    opt = problem.optimal
    return on.Structure(
        on.robot_fingerprint(problem.robot),
        tuple(sample_u(9)),
        opt.delta_control_points,
        opt.offset_control_points,
        per_freedom,
        objective,
        50,
        **rows,
    )


def _captured(monkeypatch, problem, st):
    """The NLP's (x, p, f, g) and the derivative functions built for them."""
    seen = {}
    built = nd.Lifted.problem

    def problem_of(self, x, p, f, g):
        nlp, options = built(self, x, p, f, g)
        seen.update(x=x, p=p, f=f, g=nlp["g"], **options)
        return nlp, options

    monkeypatch.setattr(nd.Lifted, "problem", problem_of)
    nlp = on.OptimalNLP(problem.robot, st)
    return nlp, seen


def _random_point(nlp, problem, rng):
    seed = on.Seed(
        np.full((nlp.st.n_delta, nlp.nd), 0.5)
        + 0.05 * rng.standard_normal((nlp.st.n_delta, nlp.nd)),
        3.0 * rng.standard_normal((nlp.st.n_off, 3)),
    )
    x0 = nlp.declaration.initial(seed)
    return x0 + 0.01 * rng.standard_normal(x0.shape), nlp.params(problem)


PAYLOAD = PROBLEMS / "payload.yaml"
JOINTS = PROBLEMS / "joint_limits.yaml"
CASES = {
    "smooth": (PROBLEMS / "paper.yaml", {}),
    "fast, per freedom": (PROBLEMS / "paper.yaml", {"objective": "fast", "per_freedom": True}),
    "margin": (PROBLEMS / "paper.yaml", {"objective": "margin"}),
    "fast": (PROBLEMS / "paper.yaml", {"objective": "fast"}),
    "statics": (PAYLOAD, {"statics": "load"}),
    "joints and pairs": (JOINTS, {"joints": (0, 6, 12), "pairs": (2, 5)}),
    "statics, fast, per freedom": (
        PAYLOAD,
        {"statics": "load", "objective": "fast", "per_freedom": True},
    ),
    "joints and pairs, margin, per freedom": (
        JOINTS,
        {"joints": (3, 9), "pairs": (0,), "objective": "margin", "per_freedom": True},
    ),
}


@pytest.mark.parametrize("case", list(CASES))
def test_assembled_derivatives_equal_casadis_own(monkeypatch, case):
    path, changes = CASES[case]
    problem = ho.load_problem(path)
    if changes.get("statics") == "load":
        changes = {**changes, "statics": problem.load.statics_key()}
    monkeypatch.setenv("HYBRID_OPT_COMPILE", "0")
    nlp, seen = _captured(monkeypatch, problem, _structure(problem, **changes))
    x, p, f, g = seen["x"], seen["p"], seen["f"], seen["g"]
    lam_f, lam_g = ca.MX.sym("lam_f"), ca.MX.sym("lam_g", g.shape[0])
    jac_ref = ca.Function("jac_ref", [x, p], [ca.jacobian(g, x)])
    hess_ref = ca.Function(
        "hess_ref", [x, p, lam_f, lam_g], [ca.triu(ca.hessian(lam_f * f + ca.dot(lam_g, g), x)[0])]
    )
    rng = np.random.default_rng(7)
    for _ in range(3):
        x0, p0 = _random_point(nlp, problem, rng)
        lf, lg = rng.uniform(0.5, 2.0), rng.standard_normal(g.shape[0])
        g_mine, jac_mine = seen["jac_g"](x0, p0)
        jac = np.asarray(ca.densify(jac_ref(x0, p0)))
        assert np.abs(jac).max() > 1.0  # a Jacobian worth comparing
        np.testing.assert_allclose(np.asarray(ca.densify(jac_mine)), jac, rtol=1e-9, atol=1e-9)
        np.testing.assert_allclose(
            np.asarray(g_mine).ravel(),
            np.asarray(ca.Function("g", [x, p], [g])(x0, p0)).ravel(),
            rtol=1e-12,
            atol=1e-12,
        )
        hess = np.asarray(ca.densify(hess_ref(x0, p0, lf, lg)))
        mine = np.asarray(ca.densify(seen["hess_lag"](x0, p0, lf, lg)))
        scale = np.abs(hess).max()
        assert scale > 1e-3
        np.testing.assert_allclose(mine, hess, rtol=1e-9, atol=1e-9 * scale)


def test_a_kernel_entering_a_constraint_nonlinearly_is_refused():
    z = ca.SX.sym("z", 2)
    kernel = nd.differentiated(ca.Function("k", [z], [z[0] * z[1]]), 1)
    zz = ca.MX.sym("Z", 2, 3)
    calls = nd.Lifted()
    (y,) = calls.call(kernel, 3, [zz], [])
    x = ca.vec(zz)
    with pytest.raises(ValueError, match="not affine"):
        calls.problem(x, ca.MX.sym("p", 0), ca.sumsqr(x), ca.vec(y) ** 2)


def test_a_kernel_input_that_is_not_a_variable_is_refused():
    z = ca.SX.sym("z", 2)
    kernel = nd.differentiated(ca.Function("k", [z], [z[0] * z[1]]), 1)
    zz = ca.MX.sym("Z", 2, 3)
    calls = nd.Lifted()
    (y,) = calls.call(kernel, 3, [2 * zz], [])
    x = ca.vec(zz)
    with pytest.raises(ValueError, match="not a selection"):
        calls.problem(x, ca.MX.sym("p", 0), ca.sumsqr(x), ca.vec(y))


def test_a_constant_input_that_depends_on_the_variables_is_refused():
    z, c = ca.SX.sym("z", 2), ca.SX.sym("c", 2)
    kernel = nd.differentiated(ca.Function("k", [z, c], [z[0] * z[1] * c[0]]), 1)
    zz = ca.MX.sym("Z", 2, 3)
    calls = nd.Lifted()
    (y,) = calls.call(kernel, 3, [zz], [zz**2])
    x = ca.vec(zz)
    with pytest.raises(ValueError, match="constant input depends"):
        calls.problem(x, ca.MX.sym("p", 0), ca.sumsqr(x), ca.vec(y))
