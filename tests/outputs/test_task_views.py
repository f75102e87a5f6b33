"""A task's views: its animation (every segment on one timeline, the waypoints and stops
marked), its report (waypoints and segments), its video and ``view`` of its folder."""

from __future__ import annotations

import copy
import html
import json
import re

import numpy as np
import pytest
import yaml

from conftest import PROBLEMS
from hybrid_opt.cli import main
from hybrid_opt.outputs import task_scene, write_video
from hybrid_opt.outputs._files import read_path_csv
from hybrid_opt.problem._task import task_from_dict
from hybrid_opt.runs import run_task, written_profiles

SQUARE = yaml.safe_load((PROBLEMS / "task_square.yaml").read_text())
SQUARE["robot"] = str(PROBLEMS / "robots" / "default.yaml")
# a dwell at the start, one of 0.123 s at the third corner (held 13 periods at 100 Hz) and
# one of 0.2 s at the goal
SQUARE["waypoints"][0] = {"pose": SQUARE["waypoints"][0], "dwell": 0.05}
SQUARE["waypoints"][3]["dwell"] = 0.123
SQUARE["waypoints"][4] = {"pose": SQUARE["waypoints"][4], "dwell": 0.2}


@pytest.fixture(scope="module")
def square_views(tmp_path_factory):
    out = tmp_path_factory.mktemp("task-views")
    task = task_from_dict(copy.deepcopy(SQUARE))
    outcome = run_task(task, ["nominal"], out=out)
    assert outcome.certified("nominal")
    return task, outcome, out


def _page_data(page: str) -> dict:
    return json.loads(re.search(r'id="hv-data">(.*?)</script>', page, re.S).group(1))


def test_the_views_are_written_and_recorded(square_views):
    _, _, out = square_views
    summary = json.loads((out / "summary.json").read_text())
    assert summary["views"] == {"animation.html": "written", "report.html": "written"}


def test_the_animation_draws_the_profile_across_every_segment(square_views):
    """Every frame's drawn legs are the profile CSV's legs at the frame's time (to the
    page's 0.01 mm), so each frame sits on the right segment at the right u; the frames span
    the whole task, dwells included."""
    _, _, out = square_views
    data = _page_data((out / "animation.html").read_text())
    m = data["methods"]["nominal"]
    csv = read_path_csv(out / "nominal_profile.csv")
    t = np.asarray(m["t"])
    rows = np.searchsorted(csv["t"], t - 1e-9)
    np.testing.assert_allclose(csv["t"][rows], t, atol=1e-9)
    legs = np.column_stack([csv[f"l{i}"] for i in range(1, 10)])[rows]
    np.testing.assert_allclose(np.asarray(m["legs"]), legs, atol=0.006)
    segments = csv["segment"][rows]
    assert set(np.unique(segments)) == {0, 1}
    assert m["duration"] == pytest.approx(csv["t"][-1], abs=1e-9)
    assert t[-1] == pytest.approx(csv["t"][-1], abs=1e-9)


def test_the_stops_are_marked_on_the_timeline_and_in_the_scene(square_views):
    """The slider's stops are the profile's rests: the start held for its dwell (5 periods),
    the third corner from its arrival for 13 periods (0.123 s rounded up to the clock), the
    goal for 20; the scene marks start, the two pass-through corners, stop 1 and the goal."""
    _, _, out = square_views
    page = (out / "animation.html").read_text()
    data = _page_data(page)
    stops = data["methods"]["nominal"]["stops"]
    csv = read_path_csv(out / "nominal_profile.csv")
    assert len(stops) == 3
    assert stops[0] == pytest.approx([0.0, 0.05], abs=1e-9)
    at_corner = (csv["segment"] == 0) & (csv["u"] == 1.0)
    arrive = float(csv["t"][at_corner].min())
    assert stops[1] == pytest.approx([arrive, arrive + 0.13], abs=1e-9)
    assert stops[2][1] - stops[2][0] == pytest.approx(0.2, abs=1e-9)
    assert stops[2][1] == pytest.approx(csv["t"][-1], abs=1e-9)
    # every leg is still while the robot rests at the corner
    rest = (csv["t"] >= stops[1][0] - 1e-9) & (csv["t"] <= stops[1][1] + 1e-9)
    assert np.all(csv["v1"][rest] == 0.0)
    marks = data["figure"]["data"][data["traces"]["ends"]]
    assert marks["name"] == "waypoints"
    assert marks["text"] == ["start", "via", "via", "stop 1", "goal"]
    assert 'list="stops"' in page
    assert "stop 1 at t = " in page


def test_the_report_shows_the_waypoints_and_each_segment(square_views):
    task, outcome, out = square_views
    page = (out / "report.html").read_text()
    assert "<h1>task-square: plan report</h1>" in page
    waypoints = re.search(r'<table id="waypoints">(.*?)</table>', page, re.S).group(1)
    assert waypoints.count("<tr>") == 1 + len(task.waypoints)  # the header and each waypoint
    assert waypoints.count("pass through") == 2
    segments = re.search(r"<table id='segments-nominal'>(.*?)</table>", page, re.S).group(1)
    parts = outcome.summary("nominal")["segments"]
    for k, p in enumerate(parts):
        assert html.escape(task.segment_label(k)) in segments
        assert f"{p['duration_s']:.3g}" in segments
    assert 'href="animation.html"' in page and "task.png" in page


def test_a_task_video_films_the_whole_task(square_views, tmp_path):
    """The video's frames are the task's at its rate (here 4 fps, to keep it short): the
    whole timeline, as many frames as the scene holds."""
    _, outcome, _ = square_views
    scene = task_scene(outcome, written_profiles(outcome), fps=4)
    frames = scene.frames["nominal"]
    assert frames.t[0] == 0.0 and frames.t[-1] == pytest.approx(frames.duration_s)
    assert len(frames.t) == pytest.approx(4 * frames.duration_s, abs=2)
    path, msg = write_video(scene, tmp_path, method="nominal", fps=4)
    assert path is not None and path.stat().st_size > 1000, msg
    assert f"{len(frames.t)} frames" in msg


def test_solve_video_and_view_of_a_task(tmp_path, capsys, monkeypatch):
    """``solve TASK --video`` writes the task's video beside its files; ``view`` opens its
    report."""
    import hybrid_opt.outputs._video as video

    monkeypatch.setattr(video, "VIDEO_FPS", 3.0)  # a short film: the frames are the task's
    task_file = tmp_path / "t.yaml"
    body = copy.deepcopy(SQUARE)
    body["samples"] = 41
    task_file.write_text(yaml.safe_dump(body))
    out = tmp_path / "o"
    assert main(["solve", str(task_file), "--method", "nominal", "--video", "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    assert re.search(r"video: .*animation\.(mp4|gif) \(nominal .*, \d+ frames", printed), printed
    assert (out / "animation.mp4").is_file() or (out / "animation.gif").is_file()
    assert main(["view", str(out), "--no-browser"]) == 0
    assert capsys.readouterr().out.strip() == str((out / "report.html").resolve())
