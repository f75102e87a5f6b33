"""``hybrid-opt verify PROBLEM FILE.csv``: PASS (exit 0) on the files a solve writes, FAIL
(exit 3) naming the first failure, and one line on stderr (exit 2) for a file of another
shape, a missing column, a missing file or a bad problem; nothing is written."""

from __future__ import annotations

import shutil

import pytest

from conftest import PROBLEMS
from hybrid_opt.cli import main

PAPER = str(PROBLEMS / "paper.yaml")


@pytest.fixture(scope="module")
def solved(tmp_path_factory):
    out = tmp_path_factory.mktemp("verify-cli")
    rc = main(["solve", PAPER, "--method", "optimal", "--out", str(out), "--no-plots"])
    assert rc == 0
    return out


def _run(capsys, *args) -> tuple[int, list[str], list[str]]:
    rc = main(["verify", *map(str, args)])
    cap = capsys.readouterr()
    return rc, cap.out.splitlines(), cap.err.splitlines()


def test_the_files_of_a_solve_pass(solved, capsys):
    rc, out, err = _run(capsys, PAPER, solved / "optimal_profile.csv")
    assert (rc, err) == (0, [])
    assert out[0] == (
        f"PASS: {solved / 'optimal_profile.csv'}: every check holds (profile CSV, "
        "302 rows, problem paper-example)"
    )
    assert any("pose error against the optimal planner's splines" in line for line in out)
    assert out[-1].startswith("  note: last row at t = 3.00047 s, 0.465 ms after the clock's")
    rc, out, _ = _run(capsys, PAPER, solved / "optimal_path.csv")
    assert rc == 0 and out[0].startswith("PASS: ")
    assert any(line.startswith("  between rows on the optimal planner's splines") for line in out)


def test_an_edited_profile_fails_with_exit_3_and_its_first_failure(solved, tmp_path, capsys):
    lines = (solved / "optimal_profile.csv").read_text().splitlines()
    k = lines[0].split(",").index("l3")
    cells = lines[101].split(",")  # row 100
    cells[k] = repr(float(cells[k]) + 0.5)
    lines[101] = ",".join(cells)
    for name in ("optimal_path.csv", "summary.json"):
        shutil.copy(solved / name, tmp_path / name)
    (tmp_path / "optimal_profile.csv").write_text("\n".join(lines) + "\n")
    rc, out, err = _run(capsys, PAPER, tmp_path / "optimal_profile.csv")
    assert (rc, err) == (3, [])
    # 0.5 mm in one set-point: the second difference centred on the row before breaks first
    assert out[0].startswith(f"FAIL: {tmp_path / 'optimal_profile.csv'}: rows 98..100 (t = 0.99 s")
    assert "leg 3 acceleration" in out[0] and "above a_max 100 mm/s^2" in out[0]
    assert out[1].endswith("checks fail)")


def test_the_planned_path_can_be_named(solved, tmp_path, capsys):
    shutil.copy(solved / "optimal_profile.csv", tmp_path / "optimal_profile.csv")
    rc, out, _ = _run(capsys, PAPER, tmp_path / "optimal_profile.csv")
    assert rc == 0 and any("no planned path CSV beside the profile" in line for line in out)
    rc, out, _ = _run(
        capsys, PAPER, tmp_path / "optimal_profile.csv", "--path", solved / "optimal_path.csv"
    )
    assert rc == 0 and any("the optimal planner's splines" in line for line in out)


@pytest.mark.parametrize(
    ("body", "message"),
    [
        ("a,b,c\n1,2,3\n", "not a path or profile CSV of hybrid_opt"),
        ("t,u,l1\n0,0,1\n", "a profile CSV without the columns l2, l3, l4, l5, l6, l7, ..."),
        ("u,x,y\n0,0,1\n", "a path CSV without the columns z, alpha, beta, gamma, delta_z"),
        ("", "empty: a path or profile CSV has a header and rows"),
    ],
)
def test_a_file_of_another_shape_is_refused_in_one_line(tmp_path, capsys, body, message):
    bad = tmp_path / "mine.csv"
    bad.write_text(body)
    before = sorted(p.name for p in tmp_path.iterdir())
    rc, out, err = _run(capsys, PAPER, bad)
    assert (rc, out, len(err)) == (2, [], 1)
    assert err[0].startswith(f"hybrid-opt: error: {bad}: ") and message in err[0]
    assert sorted(p.name for p in tmp_path.iterdir()) == before  # nothing written


def test_missing_files_and_bad_arguments_exit_2(solved, tmp_path, capsys):
    rc, _, err = _run(capsys, PAPER, tmp_path / "none.csv")
    assert (rc, err) == (2, [f"hybrid-opt: error: {tmp_path / 'none.csv'}: no such file"])
    rc, _, err = _run(capsys, tmp_path / "none.yaml", solved / "optimal_path.csv")
    assert rc == 2 and len(err) == 1 and "none.yaml" in err[0]
    rc, _, err = _run(capsys, PAPER, solved / "optimal_path.csv", "--factor", "1")
    assert rc == 2 and err == ["hybrid-opt: error: verify: factor must be an integer >= 2, got 1"]
