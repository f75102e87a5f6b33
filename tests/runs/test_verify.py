"""``hybrid_opt.verify``: the files the runs write pass (and the uncertified nominal paths
fail where their summaries say), edits that break a limit only between two rows or at one
row are found and named, a hand-written CSV passes, and files of another shape are refused.
Units: mm, rad, s, N."""

from __future__ import annotations

import json
import shutil

import numpy as np
import pytest
from _csv_edits import columns as _columns
from _csv_edits import edit_cell as _edit

import hybrid_opt as ho
from conftest import PROBLEMS
from hybrid_opt.errors import InputError
from hybrid_opt.paths import nominal_of
from hybrid_opt.runs._verifier_table import divided_differences, quantum

PAYLOAD = ho.load_problem(PROBLEMS / "payload.yaml")
JOINTS = ho.load_problem(PROBLEMS / "joint_limits.yaml")  # the joint and clearance columns


@pytest.fixture(scope="module")
def payload_out(tmp_path_factory):
    out = tmp_path_factory.mktemp("payload-verify")
    ho.run(PAYLOAD, "all", out=out, plots=False)
    return out


def _write(file, names, rows) -> None:
    """A CSV at full precision (repr of every float)."""
    body = [",".join(repr(float(x)) for x in row) for row in rows]
    file.write_text("\n".join([",".join(names), *body]) + "\n")


@pytest.fixture(scope="module")
def joints_out(tmp_path_factory):
    out = tmp_path_factory.mktemp("joints-verify")
    ho.run(JOINTS, "all", out=out, plots=False)
    return out


@pytest.mark.parametrize("name", ["paper", "payload", "joint_limits"])
def test_every_file_a_run_writes_passes_and_the_uncertified_nominal_fails_where_it_breaks(
    name, paper, request
):
    problem, out = {
        "paper": (paper, request.getfixturevalue("paper_run")[1]),
        "payload": (PAYLOAD, request.getfixturevalue("payload_out")),
        "joint_limits": (JOINTS, request.getfixturevalue("joints_out")),
    }[name]
    summary = json.loads((out / "summary.json").read_text())["results"]
    files = sorted(out.glob("*.csv"))
    assert len(files) >= 6
    # which method each file is of, as summary.json records it
    written = {s[k]: m for m, s in summary.items() for k in ("path_file", "profile_file")}
    assert set(written) - {None} == {f.name for f in files}
    for file in files:
        method = written[file.name]
        report = ho.verify(problem, file)
        if file.stem.endswith("_profile"):
            assert report.kind == "profile" and report.passed, report.lines()
            assert report.rows == summary[method]["profile_rows"]
            # the replay against the planner's own curve, to forward kinematics' accuracy
            replay = next(c for c in report.checks if c.name.startswith("replay"))
            assert "(tolerance 1e-06 mm, 1e-08 rad)" in replay.detail
            assert any("ms after the clock's tick" in n for n in report.notes)
            continue
        assert report.kind == "path"
        if summary[method]["certified"]:
            assert report.passed, report.lines()
            continue
        # the nominal path: the verdict of its certification, where it says
        worst = summary[method]["violations"][0]
        first = report.first_failure
        assert not report.passed and report.exit_code == 3
        assert (first.measure, first.leg) == (worst["measure"], worst["leg"])
        assert first.value > first.limit
        assert first.u == pytest.approx(worst["u_from"], abs=0.011)


def test_the_last_rows_note_states_how_far_it_lies_past_the_tick(paper_run):
    file = paper_run[1] / "optimal_profile.csv"
    t = _columns(file)["t"]
    report = ho.verify(PROBLEMS / "paper.yaml", file)
    gap_ms = 1e3 * (t[-1] - (len(t) - 2) / 100)
    assert 0 < gap_ms < 10
    assert any(f"{gap_ms:.3g} ms after the clock's tick" in n for n in report.notes)
    clock = report.checks[0]
    assert clock.points == len(t) and clock.failures == 0


def test_a_leg_edited_so_that_only_the_speed_between_two_rows_breaks_fails_there(
    paper, paper_run, tmp_path
):
    """Leg 3's speed limit set just above its fastest row (28.1 mm/s in paper.yaml's optimal
    profile): one set-point moved by 0.3 um makes the speed between two rows exceed it while
    every row's own v column stays within it."""
    out = paper_run[1]
    cols = _columns(out / "optimal_profile.csv")
    t, l3 = cols["t"], cols["l3"]
    speed = np.diff(l3) / np.diff(t)
    r = int(np.argmax(np.abs(speed)))  # the gap between rows r and r + 1
    cap = float(np.max(np.abs(cols["v3"]))) + 0.02
    v_max = paper.v_max.copy()
    v_max[2] = cap
    problem = paper.replace(timing={"v_max": v_max.tolist()})
    for name in ("optimal_path.csv", "summary.json"):
        shutil.copy(out / name, tmp_path / name)
    shutil.copy(out / "optimal_profile.csv", tmp_path / "optimal_profile.csv")
    assert ho.verify(problem, tmp_path / "optimal_profile.csv").passed  # the file as written
    sign = np.sign(speed[r])
    delta = (sign * (cap + 0.01) - speed[r]) * (t[r + 1] - t[r])
    _edit(out / "optimal_profile.csv", tmp_path / "optimal_profile.csv", r + 1, "l3",
          l3[r + 1] + delta)  # fmt: skip
    report = ho.verify(problem, tmp_path / "optimal_profile.csv")
    first = report.first_failure
    assert not report.passed
    assert (first.measure, first.leg, first.row) == ("speed", 3, r)
    assert first.value == pytest.approx(cap + 0.01, abs=1e-6) and first.limit == cap
    assert f"between rows {r} and {r + 1}" in first.message
    v_check = next(c for c in report.checks if c.name.startswith("v1..v9"))
    assert v_check.failures == 0  # every row's own v within it
    accel = next(c for c in report.checks if c.name.startswith("acceleration"))
    assert accel.failures == 0  # 0.3 um: the second differences move by 3 mm/s^2 at most


def test_a_path_row_edited_beyond_the_stroke_fails_at_that_row_and_leg(paper_run, tmp_path):
    out = paper_run[1]
    r = 90
    _edit(out / "optimal_path.csv", tmp_path / "optimal_path.csv", r, "l3", 326.11 + 0.2)
    report = ho.verify(PROBLEMS / "paper.yaml", tmp_path / "optimal_path.csv")
    first = report.first_failure
    assert (first.measure, first.leg, first.row) == ("stroke_max", 3, r)
    assert first.value == pytest.approx(326.31) and first.limit == pytest.approx(326.11)
    assert first.message.startswith(f"row {r} (u = 0.9): leg 3 at 326.310000 mm")
    # the l3 cell no longer agrees with the row's pose and Delta either
    cols = next(c for c in report.checks if c.name.startswith("written columns"))
    assert cols.failures == 1


def _hand_written(tmp_path, problem, t_end: float):
    """A path CSV (21 samples, 9 decimals) and a profile CSV (100 Hz, legs to 6 decimals)
    of the nominal septic path at constant Delta, timed by the septic law u = s(t / T);
    returns the leg speeds (mm/s)."""
    s = np.polynomial.Polynomial([0, 0, 0, 0, 35, -84, 70, -20])
    nominal = nominal_of(problem)
    d = np.full(3, problem.delta)

    def q(u, k):
        return np.hstack([nominal.poses(u, k), np.tile(d if k == 0 else 0 * d, (len(u), 1))])

    u = np.linspace(0, 1, 21)
    legs = problem.robot.leg_lengths(nominal.poses(u), np.tile(d, (len(u), 1)))
    path = np.column_stack([u, nominal.poses(u), np.tile(d, (len(u), 1)), legs])
    header = "u,x,y,z,alpha,beta,gamma,delta_z,delta_alpha,delta_beta," + ",".join(
        f"l{i}" for i in range(1, 10)
    )
    np.savetxt(tmp_path / "hand_path.csv", path, fmt="%.9f", delimiter=",", header=header,
               comments="")  # fmt: skip
    n = round(t_end * 100) + 1
    t = np.arange(n) / 100
    tau = t / t_end
    uu = s(tau)
    ud, udd = s.deriv(1)(tau) / t_end, s.deriv(2)(tau) / t_end**2
    lg, dl, ddl = problem.robot.leg_derivatives(q(uu, 0), q(uu, 1), q(uu, 2))
    v = dl * ud[:, None]
    a = ddl * ud[:, None] ** 2 + dl * udd[:, None]
    prof = np.column_stack([t, uu, lg, v, a])
    header = "t,u," + ",".join(f"{c}{i}" for c in "lva" for i in range(1, 10))
    fmt = ["%.2f", "%.9f"] + ["%.6f"] * 27
    np.savetxt(tmp_path / "hand_profile.csv", prof, fmt=fmt, delimiter=",", header=header,
               comments="")  # fmt: skip
    return v


def test_a_hand_written_path_and_profile_pass(tmp_path):
    problem = ho.load_problem(PROBLEMS / "nominal_ok.yaml")
    v = _hand_written(tmp_path, problem, 6.0)
    assert np.max(np.abs(v) / problem.v_max) > 0.3  # a motion worth checking
    path = ho.verify(problem, tmp_path / "hand_path.csv")
    assert path.passed, path.lines()
    assert any("leg space only" in n for n in path.notes)
    prof = ho.verify(problem, tmp_path / "hand_profile.csv", path_csv=tmp_path / "hand_path.csv")
    assert prof.passed, prof.lines()
    assert prof.rows == 601 and not any("clock" in n for n in prof.notes)
    replay = next(c for c in prof.checks if c.name.startswith("replay"))
    # a cubic spline through 21 samples of the septic path: within POSE_TOL_SAMPLES
    assert "a cubic spline through hand_path.csv" in replay.detail
    # too fast a time law for the same path fails on the legs' own columns and speeds
    _hand_written(tmp_path, problem, 1.0)
    fast = ho.verify(problem, tmp_path / "hand_profile.csv", path_csv=tmp_path / "hand_path.csv")
    assert fast.first_failure.measure in ("v", "a", "acceleration")


def test_the_print_precision_tolerance_covers_rounding_and_no_more():
    rng = np.random.default_rng(4)
    t = np.arange(40) / 100
    y = np.sin(3 * t)[:, None] * 250 + rng.normal(size=(40, 1))
    printed = np.round(y, 3)
    q = quantum([f"{x:.3f}" for x in printed[:, 0]], printed[:, 0])
    np.testing.assert_allclose(q, 5e-4)
    for order in (1, 2, 3):
        exact, _ = divided_differences(t, y, np.zeros_like(y), order)
        got, err = divided_differences(t, printed, q[:, None], order)
        assert np.all(np.abs(got - exact) <= err)
        # the bound is the worst case of the rounding: 2q/dt, 4q/dt^2, 8q/dt^3 (scaled by k!)
        np.testing.assert_allclose(err, [0.1, 20.0, 4000.0][order - 1], rtol=1e-9)
    full = quantum([repr(236.2), repr(235.55059992340870)], np.array([236.2, 235.5505999234087]))
    np.testing.assert_array_equal(full, np.spacing([236.2, 235.5505999234087]))
    assert quantum(["1.5e-05", "2"], np.array([1.5e-5, 2.0]))[0] == pytest.approx(5e-7)


def test_recomputed_forces_fail_a_motion_too_fast_for_the_load(payload_out, tmp_path):
    """The payload's optimal profile five times faster (t / 5, v * 5, a * 25), without its f
    columns, at 500 Hz with limits that allow it: its static forces are those of the
    certified path, its moving forces over the caps."""
    cols = _columns(payload_out / "optimal_profile.csv")
    scale = {"t": 0.2, "v": 5.0, "a": 25.0}
    names = ["t", "u"] + [f"{c}{i}" for c in "lva" for i in range(1, 10)]
    rows = np.column_stack([cols[n] * scale.get(n[0] if n != "u" else "u", 1.0) for n in names])
    _write(tmp_path / "fast_profile.csv", names, rows)
    fast = PAYLOAD.replace(timing={"rate_hz": 500, "v_max": 1000, "a_max": 1e5})
    report = ho.verify(fast, tmp_path / "fast_profile.csv")
    first = report.first_failure
    assert first.measure == "dynamic_force" and first.value > first.limit, report.lines()
    at_rows = next(c for c in report.checks if c.name.startswith("singularity-free at the"))
    assert at_rows.failures == 0  # the static forces hold
    # at its own pace the same rows (no f columns) pass the recomputed forces
    rows[:, 0] /= 0.2
    rows[:, 11:20] /= 5.0
    rows[:, 20:29] /= 25.0
    _write(tmp_path / "slow_profile.csv", names, rows)
    slow = ho.verify(PAYLOAD, tmp_path / "slow_profile.csv")
    assert slow.passed, slow.lines()
    forces = next(c for c in slow.checks if c.name.startswith("forces of the replayed"))
    assert forces.points == len(rows)


def test_a_row_off_the_clock_fails_and_names_it(paper_run, tmp_path):
    out = paper_run[1]
    _edit(out / "optimal_profile.csv", tmp_path / "p.csv", 7, "t", 0.07 + 2e-9)
    first = ho.verify(PROBLEMS / "paper.yaml", tmp_path / "p.csv").first_failure
    assert (first.measure, first.row) == ("clock", 7)
    assert first.t == pytest.approx(0.07) and first.limit == 0.07


def test_files_of_another_shape_are_refused_with_one_line(paper_run, tmp_path):
    bad = tmp_path / "other.csv"
    bad.write_text("a,b,c\n1,2,3\n")
    with pytest.raises(InputError, match=r"other\.csv: not a path or profile CSV") as exc:
        ho.verify(PROBLEMS / "paper.yaml", bad)
    assert "\n" not in str(exc.value)
    lines = (paper_run[1] / "optimal_profile.csv").read_text().splitlines()
    header = lines[0].split(",")
    k = header.index("v3")
    cut = "\n".join(",".join(x for j, x in enumerate(s.split(",")) if j != k) for s in lines)
    (tmp_path / "cut.csv").write_text(cut + "\n")
    with pytest.raises(InputError, match=r"cut\.csv: a profile CSV without the columns v3$"):
        ho.verify(PROBLEMS / "paper.yaml", tmp_path / "cut.csv")
    (tmp_path / "task.csv").write_text("segment," + lines[0] + "\n0.0," + lines[1] + "\n")
    with pytest.raises(InputError, match="a task's CSV"):
        ho.verify(PROBLEMS / "paper.yaml", tmp_path / "task.csv")
    (tmp_path / "nan.csv").write_text(lines[0] + "\n" + lines[1].replace("0.0", "nan", 1) + "\n")
    with pytest.raises(InputError, match=r"row 0 \(line 2\), column t: not finite"):
        ho.verify(PROBLEMS / "paper.yaml", tmp_path / "nan.csv")
    with pytest.raises(InputError, match="a task"):
        ho.verify(PROBLEMS / "task_square.yaml", paper_run[1] / "optimal_path.csv")


def test_the_path_assertion_names_a_profile_instead_of_a_key_error(paper, paper_run):
    """``testing.assert_csv_certified`` on a profile CSV: one clear InputError pointing to
    ``verify`` (which passes that same file), not ``KeyError: 'x'``."""
    from hybrid_opt.testing import assert_csv_certified

    profile = paper_run[1] / "optimal_profile.csv"
    with pytest.raises(InputError, match="a profile CSV: assert_csv_certified checks path CSVs"):
        assert_csv_certified(paper, profile)
    assert ho.verify(paper, profile).passed
