"""The comparison table labels what a user would otherwise guess: the objective the optimal
column was planned with, and whether a duration is jerk-limited."""

from __future__ import annotations

from hybrid_opt.outputs import comparison_rows


def _summary(**extra) -> dict:
    base = {
        "certified": True,
        "status": "certified",
        "min_stroke_margin": 1.0,
        "min_det_hex_ratio": 0.5,
        "min_det_tri_ratio": 0.9,
        "max_offset": 0.0,
        "max_delta_step": 0.0,
        "max_leg_step": [0.5] * 9,
        "solve_time_s": 0.1,
        "duration_s": 3.0,
        "duration_naive_s": 4.0,
        "duration_lower_bound_s": 2.0,
    }
    return {**base, **extra}


def _row(summaries: dict, label: str) -> list[str]:
    _, rows = comparison_rows(summaries)
    return dict(rows)[label]


def test_the_objective_row_names_the_optimal_columns_objective():
    summaries = {
        "nominal": _summary(),
        "optimal": _summary(objective="fast"),
        "optimal_fast": _summary(objective="fast"),
    }
    assert _row(summaries, "objective") == ["-", "fast", "fast"]


def test_the_time_law_row_marks_a_jerk_limited_duration():
    summaries = {
        "greedy": _summary(duration_s=None),
        "optimal": _summary(),
        "optimal_fast": _summary(duration_jerk_free_s=2.8),
    }
    assert _row(summaries, "time law") == ["-", "TOPP-RA", "jerk-limited"]
