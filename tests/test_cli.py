"""The hybrid-opt command: check and solve --method nominal."""

from __future__ import annotations

import json
import re

import numpy as np

from conftest import PROBLEMS
from hybrid_opt.cli import main
from hybrid_opt.output import PATH_COLUMNS, read_path_csv


def test_check_paper_reports_stroke_break_from_069(capsys):
    assert main(["check", str(PROBLEMS / "paper.yaml")]) == 0
    out = capsys.readouterr().out
    assert "start" in out and "goal" in out
    assert "singularity-free at this delta: yes" in out  # the start
    m = re.search(
        r"leg (\d) above its stroke limit \([\d.]+ > 326\.110 mm\) for u in \[([\d.]+), "
        r"1\.000\]",
        out,
    )
    assert m, out
    assert abs(float(m.group(2)) - 0.69) < 0.01


def test_solve_nominal_writes_files(tmp_path, robot):
    out = tmp_path / "o"
    rc = main(
        [
            "solve",
            str(PROBLEMS / "paper.yaml"),
            "--method",
            "nominal",
            "--out",
            str(out),
            "--no-plots",
        ]
    )
    assert rc == 3  # the paper's nominal path breaks the stroke limits
    summary = json.loads((out / "summary.json").read_text())
    res = summary["results"]["nominal"]
    assert summary["problem"] == "paper-example"
    assert res["certified"] is False and res["status"] == "not_certified"
    assert "leg 5 above its stroke limit" in res["reason"]
    assert res["min_stroke_margin"] < -15
    path = read_path_csv(out / "nominal_path.csv")
    assert list(path) == PATH_COLUMNS
    assert len(path["u"]) == 101
    poses = np.column_stack([path[k] for k in ("x", "y", "z", "alpha", "beta", "gamma")])
    legs = robot.leg_lengths(
        poses, np.column_stack([path["delta_z"], path["delta_alpha"], path["delta_beta"]])
    )
    np.testing.assert_allclose(
        legs, np.column_stack([path[f"l{i}"] for i in range(1, 10)]), rtol=1e-12
    )


def test_usage_error_is_exit_2(capsys):
    try:
        main(["solve"])
    except SystemExit as exc:
        assert exc.code == 2
    else:  # pragma: no cover
        raise AssertionError("argparse should exit")
