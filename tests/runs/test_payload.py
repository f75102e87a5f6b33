"""The force outputs of a run (problems/payload.yaml, problems/force_infeasible.yaml): path CSV
f1..f9 (static), profile CSV f1..f9 (the moving load), summary max_force_ratio, max_force,
max_dynamic_force_ratio, force_stretch and certificate.min_lower_bound.force; none of them
without force limits.

The profile's forces are recomputed from the CSV's own rows (t, u, v, a): u' and u'' from
the legs' speeds and accelerations, then the rigid-body dynamics by hand
(tests/_rigid_body_forces.py, the path's frames differentiated in u). Units: N, mm, s.
"""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest
from _rigid_body_forces import path_forces, static_forces

import hybrid_opt as ho
from conftest import PROBLEMS
from hybrid_opt.certify import dense_u
from hybrid_opt.cli import main
from hybrid_opt.outputs._files import read_path_csv
from hybrid_opt.timing._forces import row_rates

PAYLOAD = ho.load_problem(PROBLEMS / "payload.yaml")
F_MAX, CAP = 155.0, 139.5
#: the profile CSV's columns before forces existed (docs/model.md)
OLD_PROFILE = (
    ["t", "u"] + [f"l{i}" for i in range(1, 10)] + [f"v{i}" for i in range(1, 10)]
    + [f"a{i}" for i in range(1, 10)]
)  # fmt: skip
OLD_PATH = (
    ["u", "x", "y", "z", "alpha", "beta", "gamma", "delta_z", "delta_alpha", "delta_beta"]
    + [f"l{i}" for i in range(1, 10)] + ["det_hex_ratio", "det_tri_ratio"]
)  # fmt: skip
FORCE = [f"f{i}" for i in range(1, 10)]
FORCE_KEYS = ("max_force_ratio", "max_force", "max_dynamic_force_ratio", "force_stretch")


def _csv(file) -> tuple[list[str], np.ndarray]:
    lines = file.read_text().splitlines()
    return lines[0].split(","), np.loadtxt(file, delimiter=",", skiprows=1, ndmin=2)


def _cols(header, rows, names) -> np.ndarray:
    return rows[:, [header.index(n) for n in names]]


@pytest.fixture(scope="module")
def payload_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("payload")
    outcome = ho.run(PAYLOAD, "all", out=out, plots=False)
    summary = json.loads((out / "summary.json").read_text())["results"]
    return outcome, out, summary


def test_timed_methods_have_force_columns_and_figures(payload_run):
    outcome, out, summary = payload_run
    timed = sorted(outcome.profiles)
    assert "optimal" in timed, {m: r.timing.note for m, r in outcome.runs.items()}
    for method in timed:
        header, _ = _csv(out / f"{method}_profile.csv")
        assert header == OLD_PROFILE + FORCE, method
        s = summary[method]
        assert s["force_stretch"] >= 1.0
        assert 0.0 < s["max_dynamic_force_ratio"] <= CAP / F_MAX * (1 + 1e-9), s
        # the slowing is uniform and exact at the checked points: when it was needed, the
        # largest force is at its cap
        if s["force_stretch"] > 1.0:
            assert s["max_dynamic_force_ratio"] == pytest.approx(CAP / F_MAX, rel=1e-6)
            assert s["time_stretch"] >= s["force_stretch"] * (1 - 1e-9)
    for method, r in summary.items():
        if method not in timed:
            assert "max_dynamic_force_ratio" not in r and "force_stretch" not in r
            assert not (out / f"{method}_profile.csv").exists()


def test_profile_forces_recomputed_from_the_csv_rows(payload_run):
    outcome, out, summary = payload_run
    robot, load = PAYLOAD.robot, PAYLOAD.load
    for method, prof in outcome.profiles.items():
        header, rows = _csv(out / f"{method}_profile.csv")
        t, u = rows[:, header.index("t")], rows[:, header.index("u")]
        speeds = _cols(header, rows, [f"v{i}" for i in range(1, 10)])
        accels = _cols(header, rows, [f"a{i}" for i in range(1, 10)])
        forces = _cols(header, rows, FORCE)
        path, why = ho.timing_path(PAYLOAD, outcome.results[method])
        assert path is not None, why
        # u' and u'' of the rows from the CSV's own v and a (v = l' u', a = l' u'' + l'' u'^2)
        table = dataclasses.replace(prof, u=u, speeds=speeds, accels=accels)
        sd, sdd = row_rates(PAYLOAD, path, table)
        # cross-checked where the time step resolves the law: u' by differences of u over t,
        # and the legs' l' by differences of the path's legs in u
        inner = np.flatnonzero((u > 0.1) & (u < 0.9))[1:-1]
        du_dt = (u[inner + 1] - u[inner - 1]) / (t[inner + 1] - t[inner - 1])
        np.testing.assert_allclose(du_dt, sd[inner], rtol=2e-2)
        h = 1e-5
        legs_p = robot.leg_lengths(*path.curve(u[inner] + h))
        legs_m = robot.leg_lengths(*path.curve(u[inner] - h))
        v_fd = (legs_p - legs_m) / (2 * h) * sd[inner, None]
        np.testing.assert_allclose(v_fd, speeds[inner], rtol=0, atol=1e-5 * np.abs(speeds).max())
        # the forces, by hand, from those rows
        hand = path_forces(robot, load, path.curve, u, sd, sdd, du=1e-4)
        static = robot.leg_forces(*path.curve(u), load)
        err = float(np.max(np.abs(hand - forces)))
        moving = float(np.max(np.abs(forces - static)))
        msg = (
            f"{method}: {len(u)} rows, |f_csv - f_hand| <= {err:.3g} N, moving part up to "
            f"{moving:.3g} N, max |f| {np.abs(forces).max():.4f} N (cap {CAP})"
        )
        print(msg)
        assert err < 1e-3, msg
        # the dynamic part is really there (the greedy profile, the slowest at 13 s, has the
        # smallest: 0.38 N)
        assert moving > (0.3 if method == "greedy" else 0.5), msg
        assert np.all(np.abs(forces) <= CAP * (1 + 1e-6)), msg
        assert np.all(np.abs(hand) <= CAP * (1 + 1e-6)), msg
        # the summary's ratio covers the rows (and the law's knots between them)
        ratio = summary[method]["max_dynamic_force_ratio"]
        csv_ratio = float(np.abs(forces).max() / F_MAX)
        assert ratio >= csv_ratio * (1 - 1e-12), (ratio, csv_ratio)
        assert ratio - csv_ratio < 1e-3, (ratio, csv_ratio)


def test_path_csv_forces_are_the_robots_static_forces(payload_run):
    outcome, out, summary = payload_run
    robot, load = PAYLOAD.robot, PAYLOAD.load
    for method, res in outcome.results.items():
        file = out / summary[method]["path_file"]
        header, _ = _csv(file)
        assert header == OLD_PATH + FORCE, method
        csv = read_path_csv(file)
        poses = np.column_stack([csv[k] for k in ("x", "y", "z", "alpha", "beta", "gamma")])
        deltas = np.column_stack([csv[k] for k in ("delta_z", "delta_alpha", "delta_beta")])
        f_csv = np.column_stack([csv[k] for k in FORCE])
        ref = robot.leg_forces(poses, deltas, load)
        np.testing.assert_allclose(f_csv, ref, rtol=1e-9, atol=1e-9, err_msg=method)
        np.testing.assert_allclose(
            f_csv, static_forces(robot, load, poses, deltas), rtol=1e-9, atol=1e-9
        )
        # the summary's figures are those of the dense grid, which holds the samples
        s = summary[method]
        dense_poses, dense_deltas = res.path.curve(dense_u(len(res.path.u)))
        dense = np.abs(robot.leg_forces(dense_poses, dense_deltas, load))
        assert s["max_force_ratio"] == pytest.approx(float(dense.max() / F_MAX), rel=1e-12)
        np.testing.assert_allclose(s["max_force"], dense.max(axis=0), rtol=1e-12)
        assert s["max_force_ratio"] >= np.abs(f_csv).max() / F_MAX * (1 - 1e-12)
        if s["certified"]:
            assert s["max_force_ratio"] <= CAP / F_MAX
        if method == "nominal":
            assert s["max_force_ratio"] > CAP / F_MAX  # about 154.5 N / 155 N


def test_certificate_force_bound_of_every_certified_method(payload_run):
    outcome, _, summary = payload_run
    robot, load = PAYLOAD.robot, PAYLOAD.load
    u = np.linspace(0.0, 1.0, 20001)
    seen = []
    for method, s in summary.items():
        lb = s["certificate"]["min_lower_bound"]
        assert "force" in lb, method
        if not s["certified"]:
            assert lb["force"] is None or lb["force"] < 0, (method, lb)
            continue
        seen.append(method)
        path = outcome.results[method].path
        margin = CAP - np.abs(robot.leg_forces(*path.curve(u), load))
        gap = float(margin.min() - lb["force"])
        msg = f"{method}: proven {lb['force']:.6f} N, sampled {margin.min():.6f} N, gap {gap:.3g}"
        print(msg)
        assert lb["force"] >= 0.0, msg
        assert gap >= -1e-9, msg
    assert "optimal" in seen


def test_without_force_limits_no_force_outputs(tmp_path):
    plain = PAYLOAD.replace(robot=dataclasses.replace(PAYLOAD.robot, f_max=None))
    outcome = ho.run(plain, "optimal", out=tmp_path, plots=False)
    assert outcome.profiles["optimal"].forces is None
    header, rows = _csv(tmp_path / "optimal_profile.csv")
    assert header == OLD_PROFILE and len(header) == 29 and rows.shape[1] == 29
    header, rows = _csv(tmp_path / "optimal_path.csv")
    assert header == OLD_PATH and rows.shape[1] == 21
    s = json.loads((tmp_path / "summary.json").read_text())["results"]["optimal"]
    assert not [k for k in FORCE_KEYS if k in s], sorted(s)
    assert set(s["certificate"]["min_lower_bound"]) == {
        "stroke",
        "det_hex_ratio",
        "det_tri_ratio",
        "offset",
    }


def test_force_infeasible_solve_exits_3_with_every_method_infeasible(tmp_path):
    out = tmp_path / "fi"
    rc = main(["solve", str(PROBLEMS / "force_infeasible.yaml"), "--out", str(out), "--no-plots"])
    assert rc == 3
    results = json.loads((out / "summary.json").read_text())["results"]
    assert set(results) >= {"nominal", "greedy", "optimal"}
    for method, r in results.items():
        assert r["status"] == "infeasible" and r["certified"] is False, (method, r["status"])
        assert r["reason"].startswith("proven infeasible"), r["reason"]
        assert "force above its limit" in r["reason"], r["reason"]
        assert "for every" in r["reason"] and "(proven)" in r["reason"]
        assert r["duration_s"] is None
        assert not (out / f"{method}_profile.csv").exists()
        assert r["max_force_ratio"] > CAP / F_MAX, r["max_force_ratio"]


@pytest.mark.slow
def test_a_task_with_a_payload_sums_up_its_segments_forces(tmp_path):
    """The task totals of summary.json carry the force figures of its segments: the largest
    ratios, the per-leg maxima and the least proven force reserve; its profile's stops hold
    the static forces (the legs carry the load at rest)."""
    text = (PROBLEMS / "task_square.yaml").read_text()
    loaded = PROBLEMS / "robots" / "loaded.yaml"
    text = text.replace("robot: robots/default.yaml", f"robot: {loaded}")
    text += "\npayload: {mass: 5, com: [10, 0, 40]}\n"
    task_file = tmp_path / "task_payload.yaml"
    task_file.write_text(text)
    out = tmp_path / "o"
    argv = ["solve", str(task_file), "--method", "optimal", "--out", str(out), "--no-plots"]
    assert main(argv) == 0
    result = json.loads((out / "summary.json").read_text())["results"]["optimal"]
    segs = result["segments"]
    assert result["max_force_ratio"] == max(s["max_force_ratio"] for s in segs)
    assert result["max_dynamic_force_ratio"] == max(s["max_dynamic_force_ratio"] for s in segs)
    assert result["max_force"] == np.max([s["max_force"] for s in segs], axis=0).tolist()
    reserve = result["certificate"]["min_lower_bound"]["force"]
    assert reserve == min(s["certificate"]["min_lower_bound"]["force"] for s in segs) > 0
    header, rows = _csv(out / "optimal_profile.csv")
    f = _cols(header, rows, [f"f{i}" for i in range(1, 10)])
    v = _cols(header, rows, [f"v{i}" for i in range(1, 10)])
    at_rest = np.all(v == 0.0, axis=1)
    assert at_rest.sum() >= 2 and np.all(np.abs(f[at_rest]).max(axis=1) > 1.0)  # not zeros
