"""report.html in plain words: violations as sentences (not a summary's dicts) and the
offset as the largest offset with its limit, the certificate's offset as a reserve."""

from __future__ import annotations

import re

from conftest import PROBLEMS
from hybrid_opt.cli import main


def test_the_report_words_violations_and_the_offset(tmp_path):
    out = tmp_path / "paper"
    argv = ["solve", str(PROBLEMS / "paper.yaml"), "--method", "nominal,optimal"]
    assert main([*argv, "--out", str(out)]) == 0
    page = (out / "report.html").read_text()
    assert "violation: leg 5 above its stroke limit (341.414 &gt; 326.110 mm)" in page
    assert "{&#x27;measure&#x27;" not in page and "{'measure'" not in page
    # the nominal path has no offset: its largest offset is 0 of the 20 mm allowed
    nominal = page[page.index('id="method-nominal"') : page.index('id="method-optimal"')]
    assert "largest offset from the nominal path 0.000 mm (limit 20 mm)" in nominal
    optimal = page[page.index('id="method-optimal"') :]
    reserve = re.search(r"offset reserve (\d+\.\d+) mm", optimal)
    assert reserve is not None
    assert 19.0 < float(reserve.group(1)) <= 20.0
    assert re.search(r"[ ,:]offset \d", optimal) is None  # never a bare "offset 20.0000 mm"
