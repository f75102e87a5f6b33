"""The HTML page and the browser script of ``animation.html`` (plotly.js is inlined by
:func:`~hybrid_opt.outputs._animation.page_html`, so the page works offline).

The script has variants cut from one source (:data:`PAGE_SOURCE`): :data:`PAGE_SCRIPT`
colours the legs by their stroke margin; :data:`FORCE_PAGE_SCRIPT`, for a problem with force
limits whose profiles carry forces, also by ``|f| / f_max`` (a switch, force by default) and
reads the frame's largest ``|f|`` out. A source line tagged ``/*force*/`` belongs to the
second variant only, one tagged ``/*plain*/`` to the first only. Either variant, where the
robot has a leg diameter, also draws the legs as cylinders and marks each frame's closest
pair: the lines tagged ``/*cyl*/`` (``/*force,cyl*/``: with forces and cylinders).
"""

import re

__all__ = [
    "COLOURING_CONTROL",
    "CYLINDER_LEGEND",
    "FORCE_LEGEND",
    "FORCE_PAGE_SCRIPT",
    "PAGE_SCRIPT",
    "PAGE_SOURCE",
    "PAGE_TEMPLATE",
    "STROKE_LEGEND",
    "script_variant",
]

#: the page: ``str.format`` fields title, name, plotlyjs, options, colouring, notes, data,
#: script, legend (``colouring`` is empty without forces)
PAGE_TEMPLATE = """<!DOCTYPE html>
<html lang="en">
<head>
<meta charset="utf-8">
<title>{title}</title>
<style>
 body {{ font-family: sans-serif; margin: 0.6em 1em; }}
 h1 {{ font-size: 1.2em; margin: 0.2em 0; }}
 #controls {{ display: flex; flex-wrap: wrap; gap: 0.8em; align-items: center; }}
 #time {{ width: 40em; max-width: 70vw; }}
 #status {{ margin: 0.3em 0; font-family: monospace; }}
 #status.warn {{ color: #c00000; font-weight: bold; }}
 #robot {{ width: 100%; height: 78vh; }}
 .notes {{ color: #555; margin: 0.2em 0; }}
 .legend {{ color: #444; font-size: 0.9em; }}
</style>
<script>window.PlotlyConfig = {{MathJaxConfig: 'local'}};</script>
<script>{plotlyjs}</script>
</head>
<body>
<h1>{name}: the robot along each certified, timed path</h1>
<div id="controls">
 <button id="play" type="button">Play</button>
 <label>method <select id="method">{options}</select></label>
 <input id="time" type="range" min="0" max="1" step="any" value="0" aria-label="time (s)"
  list="stops"><datalist id="stops"></datalist>
 <span id="tlabel">t = 0.00 s</span>
 <label>speed <select id="speed"><option value="0.25">0.25x</option>
 <option value="0.5">0.5x</option><option value="1" selected>1x</option>
 <option value="2">2x</option></select></label>{colouring}
</div>
<div id="status"></div>
<div class="legend">{legend}</div>
{notes}
<div id="robot"></div>
<script type="application/json" id="hv-data">{data}</script>
<script>{script}</script>
</body>
</html>
"""

#: the legend without forces: ``str.format`` field stroke (the required margin, mm)
STROKE_LEGEND = """Legs are coloured by their stroke margin (distance to the nearer stroke
limit, mm); red means at or within the required margin of {stroke} mm. Grey dashes: the
nominal path; thin line: the method's timed path; thick line: the end-effector so far.
Drag to turn the view, scroll to zoom."""

#: the legend with forces: fields stroke (mm), cap (the cap's fraction of f_max, 1 -
#: margins.force) and cap_n (the cap in N)
FORCE_LEGEND = """Legs are coloured, as chosen under "legs by", by the force of each leg
under the moving load over its rating, |f| / f_max (red at or over the cap of {cap} f_max,
{cap_n}), or by their stroke margin (distance to the nearer stroke limit, mm; red at or
within the required margin of {stroke} mm). Grey dashes: the nominal path; thin line: the
method's timed path; thick line: the end-effector so far. Drag to turn the view, scroll to
zoom."""

#: added to the legend where the legs have a diameter: fields diameter and margin (mm)
CYLINDER_LEGEND = """ Each leg is drawn as a cylinder of its {diameter} mm diameter about
its axis; the red segment joins the axes of the frame's closest two legs (the smallest
clearance, axis distance less the diameter; the required margin is {margin} mm)."""

#: the switch of the legs' colouring (the page's ``colouring`` field where there are forces)
COLOURING_CONTROL = """
 <label>legs by <select id="colouring"><option value="force" selected>force |f| / f_max</option>
 <option value="stroke">stroke margin</option></select></label>"""

#: the player's source: frames, slider, play/pause, method switch (``window.hybridView``), and
#: the force lines (tagged) of the colouring switch
_SCRIPT_SOURCE = r"""
(function () {
  "use strict";
  var D = JSON.parse(document.getElementById("hv-data").textContent);
  var gd = document.getElementById("robot");
  var T = D.traces;
  var slider = document.getElementById("time");
  var label = document.getElementById("tlabel");
  var status = document.getElementById("status");
  var playBtn = document.getElementById("play");
  var methodSel = document.getElementById("method");
  var speedSel = document.getElementById("speed");
  var first = D.order.indexOf("optimal") >= 0 ? "optimal" : D.order[0];
  var state = {method: first, t: 0, playing: false, last: null, frame: 0, ready: false};
  /*force*/ var colourSel = document.getElementById("colouring");
  /*force*/ state.colouring = "force";
  /*force*/ state.maxForce = null;

  function frameAt(m, t) {
    var ts = m.t, lo = 0, hi = ts.length - 1;
    if (t >= ts[hi]) return hi;
    while (hi - lo > 1) {
      var mid = (lo + hi) >> 1;
      if (ts[mid] <= t) lo = mid; else hi = mid;
    }
    return lo;
  }
  function pt(p, i) { return [p[3 * i], p[3 * i + 1], p[3 * i + 2]]; }
  function seg(out, a, b) {
    out.x.push(a[0], b[0], null); out.y.push(a[1], b[1], null); out.z.push(a[2], b[2], null);
  }
  function poly(idx, p) {
    var o = {x: [], y: [], z: []};
    for (var j = 0; j <= idx.length; j++) {
      var q = pt(p, idx[j % idx.length]);
      o.x.push(q[0]); o.y.push(q[1]); o.z.push(q[2]);
    }
    return o;
  }
  var BASE = D.figure.data[T.base];
  /*cyl*/ var CYL = D.cylinders;
  /*cyl*/ state.closest = null;
  /*cyl*/ function unit(v) {
  /*cyl*/   var n = Math.sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2]);
  /*cyl*/   return [v[0] / n, v[1] / n, v[2] / n];
  /*cyl*/ }
  /*cyl*/ function cross(a, b) {
  /*cyl*/   return [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2],
  /*cyl*/           a[0] * b[1] - a[1] * b[0]];
  /*cyl*/ }
  /*cyl*/ function cylinders(axes, r, n) {
  /*cyl*/   var o = {x: [], y: [], z: []};
  /*cyl*/   for (var g = 0; g < axes.length; g++) {
  /*cyl*/     var a = axes[g][0], b = axes[g][1];
  /*cyl*/     var d = unit([b[0] - a[0], b[1] - a[1], b[2] - a[2]]);
  /*cyl*/     var n1 = unit(cross(d, Math.abs(d[2]) < 0.9 ? [0, 0, 1] : [1, 0, 0]));
  /*cyl*/     var n2 = cross(d, n1);
  /*cyl*/     for (var end = 0; end < 2; end++) {
  /*cyl*/       var c = end ? b : a;
  /*cyl*/       for (var j = 0; j < n; j++) {
  /*cyl*/         var th = 2 * Math.PI * j / n, cs = r * Math.cos(th), sn = r * Math.sin(th);
  /*cyl*/         o.x.push(c[0] + cs * n1[0] + sn * n2[0]);
  /*cyl*/         o.y.push(c[1] + cs * n1[1] + sn * n2[1]);
  /*cyl*/         o.z.push(c[2] + cs * n1[2] + sn * n2[2]);
  /*cyl*/       }
  /*cyl*/     }
  /*cyl*/   }
  /*cyl*/   return o;
  /*cyl*/ }
  /*cyl*/ function legAxes(p) {
  /*cyl*/   var out = [];
  /*cyl*/   for (var g = 0; g < 6; g++) out.push([[BASE.x[g], BASE.y[g], BASE.z[g]], pt(p, g)]);
  /*cyl*/   for (var h = 0; h < 3; h++) out.push([pt(p, 6 + h), pt(p, 9 + h)]);
  /*cyl*/   return out;
  /*cyl*/ }
  function legText(i, lg, mg) {
    return "leg " + (i + 1) + ": " + lg[i].toFixed(2) + " mm, margin " + mg[i].toFixed(2) + " mm";
  }
  function draw() {
    var m = D.methods[state.method];
    var k = frameAt(m, state.t);
    state.frame = k;
    var p = m.pts[k], mg = m.margins[k], lg = m.legs[k];
    var hex = {x: [], y: [], z: []}, tri = {x: [], y: [], z: []};
    var hc = [], tc = [], ht = [], tt = [];
    for (var i = 0; i < 6; i++) {
      seg(hex, [BASE.x[i], BASE.y[i], BASE.z[i]], pt(p, i));
      var s = legText(i, lg, mg);
      hc.push(mg[i], mg[i], mg[i]); ht.push(s, s, "");
    }
    for (var j = 0; j < 3; j++) {
      seg(tri, pt(p, 6 + j), pt(p, 9 + j));
      var s2 = legText(6 + j, lg, mg);
      tc.push(mg[6 + j], mg[6 + j], mg[6 + j]); tt.push(s2, s2, "");
    }
    /*force*/ var fn = m.forces ? m.forces[k] : null, fr = m.forces ? m.force_ratio[k] : null;
    /*force*/ if (fn) {
    /*force*/   var byForce = state.colouring === "force";
    /*force*/   hc = []; tc = []; ht = []; tt = [];
    /*force*/   for (var n = 0; n < 9; n++) {
    /*force*/     var c = byForce ? fr[n] : mg[n];
    /*force*/     var s3 = legText(n, lg, mg) + ", f " + fn[n].toFixed(1) + " N (" +
    /*force*/       fr[n].toFixed(3) + " f_max)";
    /*force*/     if (n < 6) { hc.push(c, c, c); ht.push(s3, s3, ""); }
    /*force*/     else { tc.push(c, c, c); tt.push(s3, s3, ""); }
    /*force*/   }
    /*force*/ }
    var a = poly([0, 1, 2, 3, 4, 5], p), e = poly([9, 10, 11], p);
    var ca = pt(p, 12), ce = pt(p, 13), tool = pt(p, 14);
    var done = {x: [], y: [], z: []};
    for (var f = 0; f <= k; f++) {
      var q = m.pts[f];
      done.x.push(q[42]); done.y.push(q[43]); done.z.push(q[44]);
    }
    var ids = [T.hex, T.tri, T.a, T.e, T.column, T.tool, T.done];
    var traces = [hex, tri, a, e, {x: [ca[0], ce[0]], y: [ca[1], ce[1]], z: [ca[2], ce[2]]},
                  {x: [tool[0]], y: [tool[1]], z: [tool[2]]}, done];
    Plotly.restyle(gd, {
      x: traces.map(function (o) { return o.x; }),
      y: traces.map(function (o) { return o.y; }),
      z: traces.map(function (o) { return o.z; }),
      "line.color": [hc, tc, "#3a5f8f", "#54278f", "#444444", "#000000", m.colour],
      text: [ht, tt, "", "", "", "", ""]
    }, ids);
    /*cyl*/ var cv = cylinders(legAxes(p), CYL.diameter / 2, CYL.sides), ci = [];
    /*cyl*/ for (var g = 0; g < 9; g++) {
    /*cyl*/   var cc = g < 6 ? hc[3 * g] : tc[3 * (g - 6)];
    /*cyl*/   for (var v = 0; v < 2 * CYL.sides; v++) ci.push(cc);
    /*cyl*/ }
    /*cyl*/ var cl = m.closest[k], cg = m.clearance[k], cp = CYL.pairs[m.pair[k] - 1];
    /*cyl*/ var ctext = "legs " + cp[0] + "-" + cp[1] + ": clearance " + cg.toFixed(2) + " mm";
    /*cyl*/ Plotly.restyle(gd, {x: [cv.x], y: [cv.y], z: [cv.z], intensity: [ci]}, [T.cylinders]);
    /*cyl*/ Plotly.restyle(gd, {x: [[cl[0], cl[3]]], y: [[cl[1], cl[4]]], z: [[cl[2], cl[5]]],
    /*cyl*/                     text: [[ctext, ctext]]}, [T.closest]);
    /*cyl*/ state.closest = {pair: m.pair[k], legs: cp, clearance: cg};
    var worst = 0;
    for (var w = 1; w < 9; w++) if (mg[w] < mg[worst]) worst = w;
    var warn = mg[worst] <= D.stroke_required;
    /*plain*/ status.className = warn ? "warn" : "";
    /*plain*/ status.textContent = state.method + ": t = " + m.t[k].toFixed(2) + " s, u = " +
      /*plain*/ m.u[k].toFixed(3) + ", min stroke margin " + mg[worst].toFixed(2) + " mm (leg " +
      /*plain*/ (worst + 1) + ")" +
      /*plain*/ (warn ? "  WITHIN THE STROKE MARGIN" : "");
    /*force*/ var big = 0, over = false, ftext = "";
    /*force*/ if (fn) {
    /*force*/   for (var b = 0; b < 9; b++) {
    /*force*/     if (Math.abs(fn[b]) > Math.abs(fn[big])) big = b;
    /*force*/     if (Math.abs(fn[b]) > D.force.caps[b]) over = true;
    /*force*/   }
    /*force*/   state.maxForce = {leg: big + 1, force: Math.abs(fn[big]), ratio: fr[big]};
    /*force*/   ftext = ", max |f| " + Math.abs(fn[big]).toFixed(1) + " N (leg " + (big + 1) +
    /*force*/     ", " + fr[big].toFixed(3) + " f_max)";
    /*force*/ } else {
    /*force*/   state.maxForce = null;
    /*force*/ }
    /*force*/ status.className = warn || over ? "warn" : "";
    /*force*/ status.textContent = state.method + ": t = " + m.t[k].toFixed(2) + " s, u = " +
    /*force*/   m.u[k].toFixed(3) + ", min stroke margin " + mg[worst].toFixed(2) + " mm (leg " +
    /*force*/   (worst + 1) + ")" + ftext +
    /*force*/   (warn ? "  WITHIN THE STROKE MARGIN" : "") + (over ? "  OVER THE FORCE CAP" : "");
    /*cyl*/ var tight = cg < CYL.margin;
    /*cyl*/ status.textContent += ", closest legs " + cp[0] + "-" + cp[1] + " (clearance " +
    /*cyl*/   cg.toFixed(2) + " mm)" + (tight ? "  BELOW THE CLEARANCE MARGIN" : "");
    /*cyl*/ if (tight) status.className = "warn";
    label.textContent = "t = " + state.t.toFixed(2) + " s / " + m.duration.toFixed(2) + " s" +
      stopAt(m, state.t);
  }
  function stopAt(m, t) {
    var s = m.stops || [];
    for (var j = 0; j < s.length; j++) {
      if (t >= s[j][0] - 1e-9 && t <= s[j][1] + 1e-9) {
        return j === 0 ? " (at the start)" : j === s.length - 1 ? " (at the goal)" :
          " (at stop " + j + ")";
      }
    }
    return "";
  }
  function markStops(m) {
    var list = document.getElementById("stops");
    while (list.firstChild) list.removeChild(list.firstChild);
    (m.stops || []).forEach(function (s) {
      var o = document.createElement("option");
      o.value = s[0];
      list.appendChild(o);
    });
  }
  function setTime(t) {
    var m = D.methods[state.method];
    state.t = Math.max(0, Math.min(m.duration, t));
    slider.value = state.t;
    draw();
  }
  function setMethod(name) {
    state.method = name;
    var m = D.methods[name];
    slider.max = m.duration;
    markStops(m);
    Plotly.restyle(gd, {x: [m.trace.x], y: [m.trace.y], z: [m.trace.z], "line.color": m.colour},
                   [T.plan]);
    setTime(Math.min(state.t, m.duration));
  }
  /*force*/ function setColouring(name) {
  /*force*/   var c = D.colouring[name];
  /*force*/   state.colouring = name;
  /*force*/   colourSel.value = name;
  /*force*/   Plotly.restyle(gd, {
  /*force*/     "line.cmin": c.cmin, "line.cmax": c.cmax, "line.colorscale": [c.colorscale],
  /*force*/     "line.colorbar.title.text": c.colorbar.title.text,
  /*force*/     "line.colorbar.tickvals": [c.colorbar.tickvals],
  /*force*/     "line.colorbar.ticktext": [c.colorbar.ticktext]
  /*force*/   }, [T.hex]);
  /*force*/   Plotly.restyle(gd, {"line.cmin": c.cmin, "line.cmax": c.cmax,
  /*force*/                       "line.colorscale": [c.colorscale]}, [T.tri]);
  /*force,cyl*/   Plotly.restyle(gd, {cmin: c.cmin, cmax: c.cmax, colorscale: [c.colorscale]},
  /*force,cyl*/                  [T.cylinders]);
  /*force*/   draw();
  /*force*/ }
  function tick(ts) {
    if (!state.playing) return;
    if (state.last !== null) {
      var dt = (ts - state.last) / 1000 * parseFloat(speedSel.value);
      var m = D.methods[state.method];
      var t = state.t + dt;
      if (t >= m.duration) { t = m.duration; pause(); }
      setTime(t);
    }
    state.last = ts;
    if (state.playing) window.requestAnimationFrame(tick);
  }
  function play() {
    var m = D.methods[state.method];
    if (state.t >= m.duration) setTime(0);
    state.playing = true; state.last = null; playBtn.textContent = "Pause";
    window.requestAnimationFrame(tick);
  }
  function pause() { state.playing = false; playBtn.textContent = "Play"; }
  playBtn.addEventListener("click", function () { if (state.playing) pause(); else play(); });
  slider.addEventListener("input", function () { pause(); setTime(parseFloat(slider.value)); });
  methodSel.addEventListener("change", function () { setMethod(methodSel.value); });
  /*force*/ colourSel.addEventListener("change", function () { setColouring(colourSel.value); });
  methodSel.value = state.method;
  Plotly.newPlot(gd, D.figure.data, D.figure.layout, D.config).then(function () {
    setMethod(state.method);
    state.ready = true;
  });
  window.hybridView = {state: state, setTime: setTime, setMethod: setMethod, play: play,
                       pause: pause, data: D};
  /*force*/ window.hybridView.setColouring = setColouring;
  /*cyl*/ window.hybridView.cylinders = function (p) {
  /*cyl*/   return cylinders(legAxes(p), CYL.diameter / 2, CYL.sides);
  /*cyl*/ };
})();
"""

_TAG = re.compile(r"^(\s*)/\*((?:force|plain|cyl)(?:,(?:force|plain|cyl))*)\*/ ?(.*)$")


def script_variant(source: str, forces: bool, cylinders: bool = False) -> str:
    """The script without forces (``forces`` False: the ``/*plain*/`` lines kept, the
    ``/*force*/`` lines dropped) or with them (the other way round), with the ``/*cyl*/``
    lines only where ``cylinders``; a line of several tags (``/*force,cyl*/``) is kept where
    each holds. Tags are removed and untagged lines kept as they are."""
    holds = {"force": forces, "plain": not forces, "cyl": cylinders}
    out = []
    for line in source.split("\n"):
        tagged = _TAG.match(line)
        if tagged is None:
            out.append(line)
        elif all(holds[tag] for tag in tagged.group(2).split(",")):
            out.append(tagged.group(1) + tagged.group(3))
    return "\n".join(out)


#: the player's whole source, every line tagged (:func:`script_variant` cuts the variants)
PAGE_SOURCE = _SCRIPT_SOURCE
#: the player in the browser: frames, slider, play/pause, method switch (``window.hybridView``)
PAGE_SCRIPT = script_variant(_SCRIPT_SOURCE, forces=False)
#: the player where there are forces: also the colouring switch (``#colouring``,
#: ``hybridView.setColouring``, ``state.colouring``) and the frame's largest |f|
#: (``state.maxForce``: leg 1..9, N, |f| / f_max)
FORCE_PAGE_SCRIPT = script_variant(_SCRIPT_SOURCE, forces=True)
