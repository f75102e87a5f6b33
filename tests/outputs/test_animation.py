"""The views of a run: the drawn geometry, animation.html, report.html, the video
and ``hybrid-opt view``; failures of a view are data, never a lost run."""

from __future__ import annotations

import hashlib
import json
import re

import numpy as np
import pytest

import hybrid_opt as ho
from conftest import PROBLEMS
from hybrid_opt.cli import main
from hybrid_opt.outputs._animation import TRACES, colour_scale, figure_dict, force_colour_scale
from hybrid_opt.outputs._animation_page import FORCE_PAGE_SCRIPT, PAGE_SCRIPT, script_variant
from hybrid_opt.outputs._scene import animated_methods, frame_indices, robot_points
from hybrid_opt.outputs._table import comparison_rows
from hybrid_opt.outputs._views import open_report

#: the issue's limit on animation.html for the paper's example
MAX_ANIMATION_BYTES = 15 * 1024 * 1024


def test_drawn_legs_have_the_model_lengths(robot):
    rng = np.random.default_rng(12)
    poses = rng.uniform(-1, 1, (40, 6)) * [40, 40, 40, 0.15, 0.15, 0.3]
    deltas = rng.uniform(0, 1, (40, 3))
    pts = robot_points(robot, poses, deltas)
    np.testing.assert_allclose(pts.legs, robot.leg_lengths(poses, deltas), atol=1e-9)
    home_tool = np.array([0.0, 0.0, robot.geometry.h_hex + robot.geometry.h_tri])
    np.testing.assert_allclose(pts.tool, poses[:, :3] + home_tool, atol=1e-9)  # tool offset 0
    np.testing.assert_allclose(pts.centre_a, robot.split(poses, deltas)["p_a"], atol=1e-12)
    assert pts.top.shape == (40, 6, 3) and pts.upper.shape == (40, 3, 3)


def test_frame_indices_decimate_to_the_frame_rate():
    t = np.arange(0, 301) * 0.01  # 3 s at 100 Hz
    idx = frame_indices(t, fps=25)
    assert idx[0] == 0 and idx[-1] == 300 and len(idx) == 76
    assert np.allclose(np.diff(t[idx]), 0.04)
    assert len(frame_indices(t, fps=25, max_frames=11)) == 11  # a long profile: fewer frames
    assert list(frame_indices(np.array([0.0]))) == [0]


def test_colour_scale_is_red_at_and_within_the_stroke_margin():
    sc = colour_scale(2.0)
    assert sc["cmin"] < 2.0 < sc["cmax"]
    f0 = (2.0 - sc["cmin"]) / (sc["cmax"] - sc["cmin"])
    reds = [c for f, c in sc["colorscale"] if f <= f0 + 1e-12]
    assert reds and set(reds) == {"#c00000"}
    assert sc["colorscale"][-1][1] != "#c00000"


def test_frames_are_the_timed_profiles(paper_run, paper):
    """Each animated method is drawn along the path its profile was timed on (the greedy
    path as its spline): the drawn legs are the profile's legs at the frame times."""
    outcome, _, _ = paper_run
    frames, skipped = animated_methods(outcome)
    assert list(frames) == ["greedy", "optimal", "optimal_fast"]
    assert skipped == {"nominal": "not certified (not_certified)"}
    for method, f in frames.items():
        prof = outcome.runs[method].timing.profile
        rows = np.searchsorted(prof.t, f.t)
        np.testing.assert_allclose(f.points.legs, prof.legs[rows], atol=1e-6)
        assert f.t[-1] == pytest.approx(prof.duration_s, abs=0.011)
        assert np.all(f.margins >= paper.margins.stroke - 1e-9)  # certified: none red
        assert 20 <= len(f.t) / f.duration_s <= 26  # about 25 frames per second


def test_paper_animation_is_self_contained_and_small(paper_run):
    _, out, _ = paper_run
    page = (out / "animation.html").read_text(encoding="utf-8")
    size = (out / "animation.html").stat().st_size
    assert size < MAX_ANIMATION_BYTES, size
    assert "Plotly" in page and "plotly.js v" in page  # the library itself, embedded
    assert not re.search(r"<(script|link|img|iframe)[^>]+(src|href)=", page)  # nothing fetched
    data = json.loads(re.search(r'id="hv-data">(.*?)</script>', page, re.S).group(1))
    assert data["order"] == ["greedy", "optimal", "optimal_fast"]
    assert "nominal: not animated" in page


def test_figure_is_valid_plotly(paper_run):
    go = pytest.importorskip("plotly.graph_objects")
    outcome, _, _ = paper_run
    frames, _ = animated_methods(outcome)
    fig = go.Figure(figure_dict(outcome.problem, frames))  # validates every attribute
    assert {t.type for t in fig.data} == {"scatter3d"}


def test_paper_report_says_which_plans_are_safe(paper_run):
    _, out, results = paper_run
    page = (out / "report.html").read_text(encoding="utf-8")
    assert 'id="verdict" class="safe"' in page
    assert "<script" not in page and 'href="animation.html"' in page
    for fig in ("platforms.png", "profiles.png", "delta.png", "measures.png"):
        assert f'alt="{fig}" src="data:image/png;base64,' in page
    methods, rows = comparison_rows(results)
    assert methods == ["nominal", "greedy", "optimal", "optimal_fast"]
    cert = dict(rows)["certified"]
    assert cert == ["NO", "yes", "yes", "yes"]
    assert dict(rows)["duration (s)"][2] == f"{results['optimal']['duration_s']:.3f}"
    assert "proven for every u" in page and "1000 intervals" in page
    assert results["nominal"]["reason"][:40] in page.replace("&#x27;", "'")


def test_untimed_run_gets_a_report_and_no_stale_animation(tmp_path, capsys):
    problem = ho.load_problem(PROBLEMS / "nominal_ok.yaml")
    out = tmp_path / "o"
    (out).mkdir()
    (out / "animation.html").write_text("an earlier run's animation")
    ho.run(problem, ["nominal"], timing=False, out=out)
    assert capsys.readouterr().err == ""  # no animation can exist: skipped without a word
    assert "earlier run" not in (out / "animation.html").read_text()
    page = (out / "report.html").read_text()
    assert "No animation" in page and "view-problems" not in page
    assert 'class="safe"' in page and "not timed" in page


def test_infeasible_run_reports_not_safe(tmp_path, capsys):
    problem = ho.load_problem(PROBLEMS / "start_out_of_stroke.yaml")
    out = tmp_path / "o"
    ho.run(problem, ["nominal", "greedy"], out=out)
    page = (out / "report.html").read_text()
    assert 'id="verdict" class="unsafe"' in page and "NOT SAFE" in page
    assert "infeasible" in page
    assert "Traceback" not in capsys.readouterr().err


def test_a_view_that_fails_does_not_lose_the_run(tmp_path, monkeypatch, capsys):
    import hybrid_opt.outputs._views

    def broken(*args, **kwargs):
        raise RuntimeError("the GPU ran away")

    monkeypatch.setattr(hybrid_opt.outputs._views, "write_animation", broken)
    out = tmp_path / "o"
    rc = main(
        ["solve", str(PROBLEMS / "nominal_ok.yaml"), "--method", "nominal", "--out", str(out)]
    )
    assert rc == 0
    err = capsys.readouterr().err
    assert "view not drawn: animation.html: RuntimeError: the GPU ran away" in err
    assert "Traceback" not in err
    assert (out / "summary.json").is_file() and (out / "nominal_path.csv").is_file()
    assert "the GPU ran away" in (out / "report.html").read_text()


def test_no_plots_writes_no_views(tmp_path):
    out = tmp_path / "o"
    args = ["solve", str(PROBLEMS / "nominal_ok.yaml"), "--method", "nominal", "--out", str(out)]
    assert main([*args, "--no-plots"]) == 0
    assert not (out / "report.html").exists() and not (out / "animation.html").exists()


def test_view_command(tmp_path, monkeypatch, capsys, paper_run):
    _, out, _ = paper_run
    assert main(["view", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "holds no report.html" in err
    assert main(["view", str(tmp_path / "missing")]) == 2
    assert "is not a folder" in capsys.readouterr().err
    assert main(["view", str(out), "--no-browser"]) == 0
    assert capsys.readouterr().out.strip() == str((out / "report.html").resolve())
    opened = []
    monkeypatch.setattr("webbrowser.open", lambda uri: opened.append(uri) or True)
    assert main(["view", str(out)]) == 0
    assert opened == [(out / "report.html").resolve().as_uri()]
    assert capsys.readouterr().out.startswith("opened ")
    monkeypatch.setattr("webbrowser.open", lambda uri: False)  # no browser on this machine
    assert main(["view", str(out)]) == 0
    assert capsys.readouterr().out.strip() == str((out / "report.html").resolve())
    assert open_report(out, browser=False)[1] is False


@pytest.mark.slow
def test_video_mp4(paper_run, tmp_path):
    pytest.importorskip("imageio_ffmpeg", reason="the 'video' extra is not installed")
    from hybrid_opt.outputs._video import write_video

    outcome, _, _ = paper_run
    path, msg = write_video(outcome, tmp_path, fps=5)
    assert path == tmp_path / "animation.mp4", msg
    head = path.read_bytes()[:12]
    assert head[4:8] == b"ftyp" and "optimal" in msg and "H.264" in msg
    assert [p.name for p in tmp_path.iterdir()] == ["animation.mp4"]  # no temp file left


@pytest.mark.slow
def test_video_falls_back_to_gif(paper_run, tmp_path, monkeypatch):
    import hybrid_opt.outputs._video as video

    def no_encoder(*args, **kwargs):
        raise ImportError("No module named 'imageio_ffmpeg'")

    monkeypatch.setattr(video, "_encode_mp4", no_encoder)
    outcome, _, _ = paper_run
    path, msg = video.write_video(outcome, tmp_path, fps=3)
    assert path == tmp_path / "animation.gif", msg
    assert path.read_bytes()[:6] == b"GIF89a" and "no encoder" in msg


def test_video_without_a_timed_path_says_so(tmp_path):
    from hybrid_opt.outputs._video import write_video

    problem = ho.load_problem(PROBLEMS / "nominal_ok.yaml")
    outcome = ho.run(problem, ["nominal"], timing=False)
    assert write_video(outcome, tmp_path) == (None, "video not written: no method has a timed path")


@pytest.mark.slow
def test_solve_video_flag(tmp_path, capsys):
    out = tmp_path / "o"
    args = ["solve", str(PROBLEMS / "nominal_ok.yaml"), "--method", "optimal", "--out", str(out)]
    assert main([*args, "--video"]) == 0
    line = [x for x in capsys.readouterr().out.splitlines() if x.startswith("video: ")]
    assert len(line) == 1 and "optimal" in line[0]
    assert (out / "animation.mp4").is_file() or (out / "animation.gif").is_file()
    assert (out / "report.html").is_file() and (out / "animation.html").is_file()


def test_names_are_escaped_in_the_views(tmp_path):
    problem = ho.load_problem(PROBLEMS / "nominal_ok.yaml").replace(name="<b>x</b> & 'y'")
    out = tmp_path / "o"
    ho.run(problem, ["nominal"], out=out)
    for name in ("report.html", "animation.html"):
        page = (out / name).read_text()
        assert "<b>x</b>" not in page and "&lt;b&gt;x&lt;/b&gt; &amp;" in page, name


#: sha256 of the paper's animation.html with plotly.js, the frame data, the method options
#: and the notes cut out (the page and its script as they are without forces)
PAPER_SKELETON_SHA256 = "9f64ec54c0576cd10d4e617c109bbbe8c6eadc0ebda2db87d225fd2a2089b2ac"


def _skeleton(page: str) -> str:
    page = re.sub(
        r"(<script>window\.PlotlyConfig = \{MathJaxConfig: 'local'\};</script>\n<script>)"
        r".*?(</script>\n</head>)",
        r"\1PLOTLY\2",
        page,
        count=1,
        flags=re.S,
    )
    page = re.sub(
        r'(<select id="method">).*?(</select>)', r"\1OPTIONS\2", page, count=1, flags=re.S
    )
    page = re.sub(r"<ul class='notes'>.*?</ul>", "NOTES", page, count=1, flags=re.S)
    return re.sub(r'(id="hv-data">).*?(</script>)', r"\1DATA\2", page, count=1, flags=re.S)


def _page_data(page: str) -> dict:
    return json.loads(re.search(r'id="hv-data">(.*?)</script>', page, re.S).group(1))


@pytest.fixture(scope="module")
def payload_page(tmp_path_factory):
    """payload.yaml's run, its frames and its animation.html (text and embedded data)."""
    from _payload_run import payload_outcome

    from hybrid_opt.outputs._animation import write_animation

    outcome = payload_outcome()
    path, _ = write_animation(tmp_path_factory.mktemp("payload-animation"), outcome)
    page = path.read_text(encoding="utf-8")
    return outcome, animated_methods(outcome)[0], page, _page_data(page)


def test_force_colour_scale_is_red_at_and_over_the_cap():
    for cap in (0.9, 0.5, 1.0):
        sc = force_colour_scale(cap)
        assert (sc["cmin"], sc["cmax"]) == (0.0, 1.0)
        fractions = [f for f, _ in sc["colorscale"]]
        assert fractions[0] == 0.0 and fractions[-1] == 1.0
        assert np.all(np.diff(fractions) > 0)
        assert {c for f, c in sc["colorscale"] if f >= cap} == {"#c00000"}
        assert "#c00000" not in {c for f, c in sc["colorscale"] if f < cap}


def test_frames_carry_the_profiles_forces(payload_page, paper_run):
    outcome, frames, _, _ = payload_page
    assert list(frames) == ["greedy", "optimal", "optimal_fast"]  # each timed method
    for method, f in frames.items():
        prof = outcome.runs[method].timing.profile
        rows = np.searchsorted(prof.t, f.t)
        np.testing.assert_array_equal(prof.t[rows], f.t)  # the frames are profile rows
        np.testing.assert_allclose(f.forces, prof.forces[rows], rtol=0, atol=1e-12)
    paper_frames, _ = animated_methods(paper_run[0])
    assert all(f.forces is None for f in paper_frames.values())  # no force limits


def test_force_page_holds_the_force_ratios_at_the_frames(payload_page):
    """The page's force ratios are |f| / f_max of the profile at the frame times (linear
    interpolation of its rows, which holds the rows themselves), N and ratio rounded."""
    outcome, frames, page, data = payload_page
    problem = outcome.problem
    f_max = np.asarray(problem.robot.f_max, dtype=float)
    assert data["force"]["f_max"] == f_max.tolist()
    assert data["force"]["caps"] == pytest.approx(problem.force_limits.tolist())
    assert data["force"]["cap_ratio"] == pytest.approx(1 - problem.margins.force)
    for method, f in frames.items():
        prof = outcome.runs[method].timing.profile
        m = data["methods"][method]
        np.testing.assert_allclose(m["t"], f.t, atol=5e-5)
        at = np.column_stack([np.interp(f.t, prof.t, prof.forces[:, i]) for i in range(9)])
        ratio = np.abs(at) / f_max
        assert np.shape(m["force_ratio"]) == (len(f.t), 9)
        np.testing.assert_allclose(m["force_ratio"], ratio, rtol=0, atol=5e-5 + 1e-12)
        np.testing.assert_allclose(m["forces"], at, rtol=0, atol=5e-3 + 1e-9)
        assert np.max(m["force_ratio"]) > 0.5  # the payload loads the legs
        assert np.all(np.abs(m["forces"]) <= np.asarray(data["force"]["caps"]) + 1e-6)
    # the switch, the force variant of the script, the legend in N and the legs' start
    assert '<select id="colouring"><option value="force" selected>' in page
    assert FORCE_PAGE_SCRIPT in page and "/*force*/" not in page
    assert "139.5 N" in page and "0.9 f_max" in page
    assert set(data["colouring"]) == {"stroke", "force"}
    assert data["colouring"]["stroke"]["cmin"] == colour_scale(problem.margins.stroke)["cmin"]
    hexlegs = data["figure"]["data"][TRACES["hex"]]["line"]
    assert (hexlegs["cmin"], hexlegs["cmax"]) == (0.0, 1.0)
    bar = hexlegs["colorbar"]
    assert "|f| / f_max" in bar["title"]["text"]
    assert bar["tickvals"] == pytest.approx([0.0, 0.9, 1.0])
    assert bar["ticktext"] == ["0 N", "0.9 = cap (139.5 N)", "1 = f_max (155 N)"]


def test_force_figure_is_valid_plotly(payload_page):
    go = pytest.importorskip("plotly.graph_objects")
    outcome, frames, _, _ = payload_page
    fig = go.Figure(figure_dict(outcome.problem, frames))
    assert fig.data[TRACES["hex"]].line.cmax == 1.0


def test_page_without_forces_is_unchanged(paper_run):
    """Without force limits: no force data, no switch, and the page of before the forces
    (its skeleton's hash; the script is the plain variant, untagged)."""
    _, out, _ = paper_run
    page = (out / "animation.html").read_text(encoding="utf-8")
    data = _page_data(page)
    assert "force" not in data and "colouring" not in data
    assert list(data) == [
        "problem",
        "stroke_required",
        "order",
        "methods",
        "traces",
        "figure",
        "config",
    ]
    for m in data["methods"].values():
        assert list(m) == ["duration", "t", "u", "pts", "legs", "margins", "trace", "colour"]
    assert 'id="colouring"' not in page and "legs by" not in page
    assert f"<script>{PAGE_SCRIPT}</script>" in page
    assert "/*" not in PAGE_SCRIPT and "colouring" not in PAGE_SCRIPT
    assert hashlib.sha256(_skeleton(page).encode()).hexdigest() == PAPER_SKELETON_SHA256


def test_script_variants():
    assert script_variant("a\n  /*force*/ b\n  /*plain*/ c\nd", True) == "a\n  b\nd"
    assert script_variant("a\n  /*force*/ b\n  /*plain*/ c\nd", False) == "a\n  c\nd"
    assert "setColouring" in FORCE_PAGE_SCRIPT and "/*" not in FORCE_PAGE_SCRIPT


def test_the_drawn_greedy_curve_is_the_one_timed_not_rebuilt(paper_run, monkeypatch):
    """The run keeps the curve each profile was timed along (``TimingOutcome.path``, the
    greedy samples' refined spline here), so drawing never refines or proves it again: with
    the refinement made to fail, the frames still come, their legs the profile's."""
    import hybrid_opt.planners

    outcome = paper_run[0]
    timed = outcome.runs["greedy"].timing
    assert timed.path is not None and timed.path is not outcome.runs["greedy"].result.path

    def refuse(*args, **kwargs):
        raise AssertionError("the timed curve was rebuilt")

    monkeypatch.setattr(hybrid_opt.planners, "timed_greedy_path", refuse)
    frames, _ = animated_methods(outcome, methods=["greedy"])
    f = frames["greedy"]
    rows = np.searchsorted(timed.profile.t, f.t)
    np.testing.assert_allclose(f.points.legs, timed.profile.legs[rows], atol=1e-9)
