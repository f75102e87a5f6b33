"""The guarded YAML reader (hybrid_opt.problem) and safe output names (hybrid_opt.outputs).

Every hostile input must end in a ProblemFileError with a one-line, bounded message, fast.
"""

from __future__ import annotations

import errno
import math
import os
import re
import stat
import time
from pathlib import Path

import pytest
import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from hybrid_opt.errors import ProblemFileError
from hybrid_opt.outputs._names import default_out_dir, slug
from hybrid_opt.problem import _yaml as safe_yaml
from hybrid_opt.problem import _yaml_bytes
from hybrid_opt.problem._yaml import load_yaml_file, parse_yaml_text

ROOT = Path(__file__).resolve().parents[2]
PROBLEM_FILES = sorted((ROOT / "problems").glob("*.yaml")) + sorted(
    (ROOT / "problems" / "robots").glob("*.yaml")
)
BACKENDS = ["c", "python"] if safe_yaml.HAVE_LIBYAML else ["python"]
FAST = 1.0  # seconds: every refusal must come well within this
LINE_LIMIT = 600  # longest message allowed (file name, field and text together)

BILLION_LAUGHS = """\
a: &a ["lol","lol","lol","lol","lol","lol","lol","lol","lol"]
b: &b [*a,*a,*a,*a,*a,*a,*a,*a,*a]
c: &c [*b,*b,*b,*b,*b,*b,*b,*b,*b]
d: &d [*c,*c,*c,*c,*c,*c,*c,*c,*c]
e: &e [*d,*d,*d,*d,*d,*d,*d,*d,*d]
f: &f [*e,*e,*e,*e,*e,*e,*e,*e,*e]
g: &g [*f,*f,*f,*f,*f,*f,*f,*f,*f]
h: &h [*g,*g,*g,*g,*g,*g,*g,*g,*g]
i: &i [*h,*h,*h,*h,*h,*h,*h,*h,*h]
"""


@pytest.fixture(params=BACKENDS)
def backend(request) -> str:
    return request.param


def _check_message(err: ProblemFileError) -> str:
    text = str(err)
    assert "\n" not in text and "\r" not in text, text
    assert text.isprintable(), text
    assert len(text) <= LINE_LIMIT, len(text)
    return text


def refused(call, *args, match: str, seconds: float = FAST, **kwargs) -> ProblemFileError:
    """``call(*args, **kwargs)`` raises a ProblemFileError matching ``match`` within ``seconds``."""
    t0 = time.perf_counter()
    with pytest.raises(ProblemFileError) as info:
        call(*args, **kwargs)
    elapsed = time.perf_counter() - t0
    assert elapsed < seconds, f"took {elapsed:.2f} s"
    text = _check_message(info.value)
    assert re.search(match, text), text
    return info.value


def text_refused(text: str, match: str, backend: str = "auto", **kwargs) -> ProblemFileError:
    return refused(parse_yaml_text, text, "p.yaml", match=match, backend=backend, **kwargs)


def write(tmp_path: Path, data: bytes | str, name: str = "p.yaml") -> Path:
    f = tmp_path / name
    f.write_bytes(data.encode() if isinstance(data, str) else data)
    return f


# --- reading the file -------------------------------------------------------------------------


def test_missing_file(tmp_path):
    err = refused(load_yaml_file, tmp_path / "nope.yaml", match=r"cannot read file: not found$")
    assert err.path == str(tmp_path / "nope.yaml") and err.field == ""


def test_parent_not_a_directory(tmp_path):
    f = write(tmp_path, "a: 1\n")
    refused(load_yaml_file, f / "x.yaml", match=r"not found \(a parent in the path is not a dir")


def test_dangling_symlink(tmp_path):
    (tmp_path / "link.yaml").symlink_to(tmp_path / "gone.yaml")
    refused(load_yaml_file, tmp_path / "link.yaml", match=r"not found \(a dangling symlink\)")


def test_symlink_loop(tmp_path):
    (tmp_path / "a.yaml").symlink_to(tmp_path / "b.yaml")
    (tmp_path / "b.yaml").symlink_to(tmp_path / "a.yaml")
    refused(load_yaml_file, tmp_path / "a.yaml", match=r"cannot read file: symlink loop")


def test_symlink_to_a_good_file_is_followed(tmp_path):
    f = write(tmp_path, "a: 1\n")
    (tmp_path / "link.yaml").symlink_to(f)
    assert load_yaml_file(tmp_path / "link.yaml") == {"a": 1}


def test_directory(tmp_path):
    refused(load_yaml_file, tmp_path, match=r"cannot read file: is a directory$")


@pytest.mark.skipif(not hasattr(os, "mkfifo"), reason="no FIFOs here")
def test_fifo_is_refused_without_blocking(tmp_path):
    fifo = tmp_path / "p.yaml"
    os.mkfifo(fifo)  # no writer: a blocking open would hang
    refused(load_yaml_file, fifo, match=r"is not a regular file \(a FIFO\)")


@pytest.mark.skipif(not Path("/dev/zero").exists(), reason="no /dev/zero")
def test_dev_zero_is_refused_fast(monkeypatch):
    def never(*args, **kwargs):
        raise AssertionError("a device must be refused from stat(), unopened")

    monkeypatch.setattr(_yaml_bytes.os, "open", never)
    refused(load_yaml_file, "/dev/zero", match=r"is not a regular file \(a character device\)")


@pytest.mark.skipif(not hasattr(os, "geteuid") or os.geteuid() == 0, reason="root reads all")
def test_permission_denied(tmp_path):
    f = write(tmp_path, "a: 1\n")
    f.chmod(0)
    try:
        refused(load_yaml_file, f, match=r"cannot read file: Permission denied$")
    finally:
        f.chmod(stat.S_IRUSR | stat.S_IWUSR)


def test_permission_denied_message(tmp_path, monkeypatch):
    f = write(tmp_path, "a: 1\n")

    def denied(*args, **kwargs):
        raise PermissionError(errno.EACCES, "Permission denied", str(f))

    monkeypatch.setattr(_yaml_bytes.os, "open", denied)
    refused(load_yaml_file, f, match=r"cannot read file: Permission denied$")


def test_other_os_error_is_named(tmp_path, monkeypatch):
    f = write(tmp_path, "a: 1\n")

    def broken(*args, **kwargs):
        raise OSError(errno.EIO, "Input/output error")

    monkeypatch.setattr(_yaml_bytes, "_read_capped", broken)
    refused(load_yaml_file, f, match=r"cannot read file: Input/output error$")


def test_nul_in_file_name(tmp_path):
    refused(load_yaml_file, str(tmp_path) + "/a\x00b.yaml", match=r"contains a NUL")


def test_file_name_with_newline_stays_on_one_line(tmp_path):
    err = refused(load_yaml_file, tmp_path / "a\nb\x1b.yaml", match=r"a\\nb\\x1b\.yaml: cannot")
    assert "\n" not in err.path


def test_huge_file_name_is_shortened(tmp_path):
    refused(load_yaml_file, tmp_path / ("x" * 5000), match=r"^\.\.\.x+: cannot read file")


def test_sparse_50_mb_file_is_refused_by_its_size(tmp_path):
    f = tmp_path / "big.yaml"
    with open(f, "wb") as fh:
        fh.truncate(50 * 2**20)  # sparse: instant, no disk used
    refused(load_yaml_file, f, match=r"file too large \(52428800 bytes; the limit is 10485760")


def test_size_limit_boundary(tmp_path):
    f = write(tmp_path, "a: 1\n" + "#" * 95)  # 100 bytes
    assert load_yaml_file(f, max_bytes=100) == {"a": 1}
    refused(load_yaml_file, f, max_bytes=99, match=r"file too large \(100 bytes; the limit is 99")


def test_reading_stops_after_max_bytes_plus_one():
    # a file that grows (or reports size 0, like /proc files) is read no further than the cap
    r, w = os.pipe()
    try:
        os.write(w, b"#" * 5000)
        os.close(w)
        w = -1
        with pytest.raises(_yaml_bytes._Refused, match=r"more than 1000 bytes"):
            _yaml_bytes._read_capped(r, 1000)
        assert len(os.read(r, 10_000)) == 5000 - 1001  # exactly max_bytes + 1 were taken
    finally:
        os.close(r)
        if w != -1:
            os.close(w)


# --- encoding ---------------------------------------------------------------------------------


def test_utf16_with_bom(tmp_path):
    f = write(tmp_path, "a: 1\n".encode("utf-16"))
    refused(load_yaml_file, f, match=r"not UTF-8 text \(starts with a UTF-16 byte-order mark")


def test_utf32_with_bom(tmp_path):
    f = write(tmp_path, "a: 1\n".encode("utf-32"))
    refused(load_yaml_file, f, match=r"not UTF-8 text \(starts with a UTF-32 byte-order mark")


def test_utf16_without_bom(tmp_path):
    f = write(tmp_path, "a: 1\n".encode("utf-16-le"))
    refused(load_yaml_file, f, match=r"not UTF-8 text \(NUL byte 0x00 at offset 1")


def test_latin1(tmp_path):
    f = write(tmp_path, "a: 1\nname: Bahn-über\n".encode("latin-1"))
    refused(load_yaml_file, f, match=r"not UTF-8 text \(byte 0xfc at offset 16, line 2\)$")


def test_binary_garbage(tmp_path):
    f = write(tmp_path, bytes(range(128, 256)) + bytes(range(128)))
    refused(load_yaml_file, f, match=r"not UTF-8 text \(byte 0x80 at offset 0, line 1\)$")


def test_nul_byte(tmp_path):
    f = write(tmp_path, b"a: 1\x00\n")
    refused(load_yaml_file, f, match=r"not UTF-8 text \(NUL byte 0x00 at offset 4")


def test_utf8_bom_is_accepted(tmp_path, backend):
    f = write(tmp_path, b"\xef\xbb\xbfname: Bahn-\xc3\xbcber\n")
    assert load_yaml_file(f, backend=backend) == {"name": "Bahn-über"}


def test_control_character(backend):
    text_refused("a: 1\nb: x\x01\n", r"control character U\+0001 at line 2, column 5", backend)


def test_lone_surrogate_in_text():
    text_refused("a: '\udc80'\n", r"not UTF-8 text \(lone surrogate")


def test_lone_surrogate_from_an_escape(backend):
    # libyaml refuses the escape itself, the pure-Python parser decodes it and we refuse it
    text_refused('a: "\\ud800"\n', r"(invalid Unicode|lone surrogate U\+D800)", backend)
    text_refused('"\\udfff": 1\n', r"(invalid Unicode|lone surrogate U\+DFFF)", backend)


def test_control_characters_from_escapes_are_kept(backend):
    # legal YAML; the validator judges the value, messages escape it
    got = parse_yaml_text('a: "\\x00\\e[31m\\n"\n', backend=backend)
    assert got == {"a": "\x00\x1b[31m\n"}
    text_refused('"\\e]0;x\\a\\n": 1\n"\\e]0;x\\a\\n": 2\n', r"'\\x1b\]0;x\\x07\\n'", backend)


# --- anchors, aliases, tags -------------------------------------------------------------------


def test_billion_laughs_is_refused_fast(tmp_path, backend):
    assert len(BILLION_LAUGHS.encode()) < 600
    f = write(tmp_path, BILLION_LAUGHS)
    err = refused(load_yaml_file, f, backend=backend, match=r": a: YAML anchors \(&a\) are not")
    assert err.field == "a" and len(err.message) < 60


def test_alias_without_anchor(backend):
    text_refused("a: 1\nb: *x\n", r"p\.yaml: b: YAML aliases \(\*x\) are not supported", backend)


def test_anchor_on_a_scalar(backend):
    text_refused("a: {b: &x 1}\n", r"a\.b: YAML anchors \(&x\)", backend)


def test_merge_key(backend):
    text_refused("a: 1\n<<: {b: 2}\n", r"merge key '<<' is not supported", backend)


def test_quoted_merge_key_is_a_plain_name(backend):
    assert parse_yaml_text("'<<': 1\n", backend=backend) == {"<<": 1}


@pytest.mark.parametrize(
    "text,tag",
    [
        ("!!python/object:os.system {}\n", "!!python/object:os.system"),
        ("a: !!python/object/apply:os.system ['ls']\n", "!!python/object/apply:os.system"),
        ("a: !!python/name:os.system ''\n", "!!python/name:os.system"),
        ("a: !!python/tuple [1, 2]\n", "!!python/tuple"),
        ("a: !!binary aGVsbG8=\n", "!!binary"),
        ("a: !!set {x, y}\n", "!!set"),
        ("a: !!omap [x: 1]\n", "!!omap"),
        ("a: !!timestamp 2024-01-01\n", "!!timestamp"),
        ("a: !mine 1\n", "!mine"),
        ("a: !!seq {x: 1}\n", "!!seq"),
        ("a: !!map [1]\n", "!!map"),
        ("a: !<tag:example.com,2000:x> 1\n", "tag:example.com,2000:x"),
    ],
)
def test_unsupported_tags(text, tag, backend):
    text_refused(text, r"unsupported YAML tag " + re.escape(tag) + "$", backend)


def test_core_tags(backend):
    text = "a: !!str 12\nb: !!float 1\nc: !!int 0x10\nd: !!bool true\ne: !!null ~\nf: ! 5\n"
    got = parse_yaml_text(text, backend=backend)
    assert got == {"a": "12", "b": 1.0, "c": 16, "d": True, "e": None, "f": "5"}
    assert isinstance(got["b"], float)
    text_refused("a: !!int x\n", r"a: 'x' is not an integer \(tagged !!int\)", backend)
    text_refused("a: !!float x\n", r"a: 'x' is not a number", backend)
    text_refused("a: !!bool yes\n", r"a: 'yes' is not true or false", backend)


# --- depth and size ---------------------------------------------------------------------------


def test_deep_flow_nesting_is_refused_fast(backend):
    # libyaml stops at its own limit of 1,000 flow levels, the pure-Python parser at ours
    text_refused("a: " + "[" * 1000 + "]" * 1000 + "\n", r"nest", backend)


def test_very_deep_nesting_is_refused_fast(backend):
    text_refused("a: " + "[" * 100_000, r"nest", backend)


def test_deep_block_nesting_is_refused(backend):
    deep = "".join(f"{'  ' * i}k:\n" for i in range(200)) + "  " * 200 + "k: 1\n"
    text_refused(deep, r"k\.k\.k.*: nested too deeply \(more than 64 levels\)$", backend)


def test_depth_limit_boundary(backend):
    ok = "a: " + "[" * 63 + "]" * 63 + "\n"  # the mapping is level 1, the lists 2 to 64
    value, lists = parse_yaml_text(ok, backend=backend)["a"], 1
    while value:
        value, lists = value[0], lists + 1
    assert lists == 63
    text_refused("a: " + "[" * 64 + "]" * 64 + "\n", r"more than 64 levels", backend)
    text_refused("a: [[1]]\n", r"a\.0: nested too deeply \(more than 2 levels\)", max_depth=2)


def test_top_level_deep_list(backend):
    text_refused("[" * 1000 + "]" * 1000, r"must be a YAML mapping of fields, got a list", backend)


def test_node_limit(backend):
    text = "a: [" + ",".join(["1"] * 2000) + "]\n"
    text_refused(text, r"a\.997: too many YAML nodes \(more than 1000\)", backend, max_nodes=1000)
    assert len(parse_yaml_text(text, backend=backend)["a"]) == 2000


def test_big_list_is_bounded_by_default():
    text = "a: [" + ",".join(["0"] * 150_000) + "]\n"  # 300 kB: under the size cap
    text_refused(text, r"too many YAML nodes \(more than 100000\)")


def test_text_size_limit():
    text_refused("a: 1\n" + "#" * 100, r"text too large \(more than 100 bytes", max_bytes=100)
    text_refused("a: 'ü'\n", r"text too large \(8 bytes; the limit is 7 bytes\)$", max_bytes=7)


def test_huge_integers_are_refused(backend):
    text_refused("a: " + "9" * 5000 + "\n", r"a: integer too large \(5000 digits\)$", backend)
    text_refused("a: 1" + "0" * 310 + "\n", r"a: integer too large \('1000", backend)
    text_refused("a: 0x" + "f" * 300 + "\n", r"a: integer too large", backend)
    assert parse_yaml_text("a: 1" + "0" * 300 + "\n", backend=backend)["a"] == 10**300


def test_limits_must_be_positive():
    for bad in ({"max_bytes": 0}, {"max_depth": -1}, {"max_nodes": 1.5}, {"backend": "rust"}):
        with pytest.raises(ValueError):
            parse_yaml_text("a: 1\n", **bad)


# --- keys -------------------------------------------------------------------------------------


def test_duplicate_key_names_the_field(backend):
    text = "name: x\nmargins: {det_hex_ratio: 0.1, stroke: 1, stroke: 2}\n"
    err = text_refused(text, r"^p\.yaml: margins\.stroke: duplicate key$", backend)
    assert err.field == "margins.stroke" and err.message == "duplicate key"


def test_duplicate_key_top_level_and_in_lists(backend):
    text_refused("a: 1\nb: 2\na: 3\n", r"^p\.yaml: a: duplicate key$", backend)
    text_refused("a:\n  - {x: 1}\n  - {x: 1, x: 2}\n", r"a\.1\.x: duplicate key$", backend)
    text_refused("a: 1\n'a': 2\n", r"^p\.yaml: a: duplicate key$", backend)


@pytest.mark.parametrize(
    "text,match",
    [
        ("1: x\n", r"^p\.yaml: key 1 is not a string"),
        ("a: {2.5: x}\n", r"^p\.yaml: a: key 2\.5 is not a string"),
        ("a: {true: x}\n", r"a: key true is not a string"),
        ("~: x\n", r"key null is not a string"),
        ("? [a]\n: x\n", r"a list cannot be a mapping key"),
        ("a: {[a]: x}\n", r"^p\.yaml: a: a list cannot be a mapping key"),
        ("{a: 1}: x\n", r"a mapping cannot be a mapping key"),
    ],
)
def test_keys_must_be_strings(text, match, backend):
    text_refused(text, match, backend)


def test_yaml12_words_are_string_keys(backend):
    got = parse_yaml_text("yes: 1\nno: 2\non: 3\noff: 4\n'1': 5\n", backend=backend)
    assert got == {"yes": 1, "no": 2, "on": 3, "off": 4, "1": 5}


def test_newline_in_key_is_escaped(backend):
    err = text_refused('a: {"k\\ney": 1, "k\\ney": 2}\n', r"a\.'k\\ney': duplicate key$", backend)
    assert err.field == "a.'k\\ney'"


def test_control_characters_in_key_are_escaped(backend):
    text_refused('"\\e[31m\\u2028": 1\n"\\e[31m\\u2028": 2\n', r"'\\x1b\[31m\\u2028'", backend)


def test_long_key_is_truncated(backend):
    key = "k" * 1000  # an implicit key is at most 1024 characters
    err = text_refused(f"{key}: 1\n{key}: 2\n", r"k\.\.\.: duplicate key$", backend)
    assert len(str(err)) < 80


def test_long_value_in_message_is_truncated(backend):
    err = text_refused("'" + "v" * 10_000 + "'\n", r"got a string \(line 1; its text", backend)
    assert len(str(err)) < 140 and "vvv" not in str(err)


def test_deep_field_path_is_bounded(backend):
    deep = "".join(f"{'  ' * i}{'k' * 30}:\n" for i in range(63)) + "  " * 63 + "a: 1\n"
    deep += "  " * 63 + "a: 2\n"
    err = text_refused(deep, r"^p\.yaml: \.\.\.k[k.]+\.a: duplicate key$", backend)
    assert len(err.field) <= 160


# --- top level and syntax ---------------------------------------------------------------------


@pytest.mark.parametrize(
    "text,match",
    [
        ("- 1\n- 2\n", r"^p\.yaml: must be a YAML mapping of fields, got a list$"),
        ("", r"got nothing \(an empty document\)$"),
        ("# just a comment\n", r"got nothing \(an empty document\)$"),
        ("---\n...\n", r"got nothing \(an empty document\)$"),
        ("hello\n", r"got a string \(line 1; its text is not shown\)"),
        ("a\nb\n", r"got a string \(lines 1 to 2; its text is not shown\)"),
        ("12\n", r"got the number 12$"),
        ("true\n", r"got the boolean true$"),
        ("a: 1\n---\nb: 2\n", r"holds more than one YAML document"),
    ],
)
def test_top_level_must_be_one_mapping(text, match, backend):
    text_refused(text, match, backend)


@pytest.mark.parametrize(
    "text,where",
    [
        ("start: [1, 2\n", "line 2, column 1"),
        ("a: b: c\n", "line 1, column 5"),
        ("a:\n\t- 1\n", "line 2, column 1"),
        ("a: 'unterminated\n", "line 2"),
        ("a: 1\n b: 2\n", "line 2"),
    ],
)
def test_syntax_errors_name_the_line(text, where, backend):
    text_refused(text, r"^p\.yaml: not valid YAML at " + where, backend)


# --- scalars: the YAML 1.2 core schema --------------------------------------------------------


@pytest.mark.parametrize(
    "literal,value",
    [
        ("1e-1", 0.1),
        ("1E5", 1e5),
        ("-2e3", -2000.0),
        (".5", 0.5),
        ("+1.5e-3", 1.5e-3),
        ("1.", 1.0),
        ("1.0", 1.0),
        ("-0.25", -0.25),
        ("1e400", math.inf),
        (".inf", math.inf),
        ("-.Inf", -math.inf),
        ("+.INF", math.inf),
        ("12", 12),
        ("-7", -7),
        ("+3", 3),
        ("0", 0),
        ("0777", 777),
        ("0x1F", 31),
        ("0o17", 15),
        ("true", True),
        ("True", True),
        ("FALSE", False),
        ("null", None),
        ("~", None),
        ("", None),
        ("yes", "yes"),
        ("no", "no"),
        ("on", "on"),
        ("off", "off"),
        ("y", "y"),
        ("1_000", "1_000"),
        ("0b101", "0b101"),
        ("-0x1F", "-0x1F"),
        ("1:20", "1:20"),
        ("2024-01-01", "2024-01-01"),
        ("inf", "inf"),
        ("1e", "1e"),
        ("'1e-1'", "1e-1"),
        ('"12"', "12"),
        ("'true'", "true"),
    ],
)
def test_yaml12_scalars(literal, value, backend):
    got = parse_yaml_text(f"a: {literal}\n", backend=backend)["a"]
    assert got == value and type(got) is type(value), (literal, got)


def test_nan_is_a_float(backend):
    got = parse_yaml_text("a: .nan\nb: .NaN\n", backend=backend)
    assert all(isinstance(v, float) and math.isnan(v) for v in got.values())


def test_block_scalars_and_unicode(backend):
    text = "note: |\n  two\n  lines\nname: 'Bahn-über-Ösen'\nemoji: \U0001f916\n"
    got = parse_yaml_text(text, backend=backend)
    assert got == {"note": "two\nlines\n", "name": "Bahn-über-Ösen", "emoji": "\U0001f916"}


# --- the project's files load as before -------------------------------------------------------

_YAML12_FLOAT = re.compile(r"[-+]?(?:\.[0-9]+|[0-9]+(?:\.[0-9]*)?)(?:[eE][-+]?[0-9]+)?\Z")


def _as_yaml12(value):
    """What yaml.safe_load's value becomes under the YAML 1.2 number rules."""
    if isinstance(value, dict):
        return {k: _as_yaml12(v) for k, v in value.items()}
    if isinstance(value, list):
        return [_as_yaml12(v) for v in value]
    if isinstance(value, str) and _YAML12_FLOAT.match(value):
        return float(value)
    return value


def test_there_are_problem_files():
    assert len(PROBLEM_FILES) >= 5
    assert any(f.parent.name == "robots" for f in PROBLEM_FILES)


@pytest.mark.parametrize("path", PROBLEM_FILES, ids=lambda p: p.relative_to(ROOT).as_posix())
def test_project_files_load_as_with_safe_load(path, backend):
    expected = _as_yaml12(yaml.safe_load(path.read_text(encoding="utf-8")))
    got = load_yaml_file(path, backend=backend)
    assert got == expected
    assert repr(got) == repr(expected)  # same types too (1 vs 1.0)


def test_yaml12_differs_from_safe_load_only_where_documented(backend):
    text = "a: 1e-1\nb: 1.0e+3\nc: 7\nd: x\n"
    assert yaml.safe_load(text) == {"a": "1e-1", "b": 1000.0, "c": 7, "d": "x"}
    assert parse_yaml_text(text, backend=backend) == {"a": 0.1, "b": 1000.0, "c": 7, "d": "x"}


# --- fuzz -------------------------------------------------------------------------------------


def _outcome(call) -> None:
    try:
        result = call()
    except ProblemFileError as err:
        _check_message(err)
    else:
        assert isinstance(result, dict)
        assert all(isinstance(k, str) for k in result)


_FUZZ = settings(
    max_examples=150,
    deadline=None,
    derandomize=True,
    suppress_health_check=[HealthCheck.function_scoped_fixture],
)


@_FUZZ
@given(data=st.binary(max_size=300))
def test_fuzz_random_bytes(tmp_path, data):
    f = tmp_path / "fuzz.yaml"
    f.write_bytes(data)
    _outcome(lambda: load_yaml_file(f))


_TOKENS = [
    "a", "b", "key", "1", "-2e3", ".5", "0x1F", "true", "yes", "~", "null", ".nan",
    ": ", ":", "- ", "-", "? ", "[", "]", "{", "}", ",", " ", "  ", "\n", "\t", "#",
    "&x", "*x", "!!str", "!!python/object:os.system", "!x", "'", '"', "\\", "|", ">",
    "---", "...", "%YAML 1.2", "<<", "ü", "\u2028", "\x85", "\ufeff", "\x01", "\x7f",
]  # fmt: skip


@_FUZZ
@given(
    parts=st.lists(st.sampled_from(_TOKENS), max_size=40),
    backend=st.sampled_from(BACKENDS),
)
def test_fuzz_yamlish_text(parts, backend):
    _outcome(lambda: parse_yaml_text("".join(parts), "fuzz.yaml", backend=backend))


@_FUZZ
@given(text=st.text(max_size=200), backend=st.sampled_from(BACKENDS))
def test_fuzz_any_text(text, backend):
    _outcome(lambda: parse_yaml_text(text, "fuzz.yaml", backend=backend, max_depth=8))


# --- names ------------------------------------------------------------------------------------

ODD_NAMES = [
    "paper-example",
    "/abs/path",
    "../../x",
    "..",
    ".",
    "",
    "x" * 5000,
    "/" * 5000,
    "a\x00b",
    "a\nb",
    "Bahn-über-Ösen",
    "CON",
    "nul.txt",
    "COM1",
    "lpt9.yaml",
    "...hidden",
    "-rf",
    "日本語",
    "C:\\Windows\\x",
    "\\\\server\\share",
    "a/../../b",
    " spaced  name ",
    "name.",
    "ﬁle／x",
    "\udc80",
]


def _safe_component(s: str, max_len: int = 64) -> None:
    assert 1 <= len(s) <= max_len
    assert re.fullmatch(r"[A-Za-z0-9_][A-Za-z0-9._-]*", s), s
    assert s not in (".", "..") and not s.endswith(".")
    assert s.split(".")[0].upper() not in ("CON", "PRN", "AUX", "NUL", "COM1", "LPT9")


@pytest.mark.parametrize("name", ODD_NAMES, ids=range(len(ODD_NAMES)))
def test_slug_is_one_safe_component(name):
    s = slug(name)
    _safe_component(s)
    assert slug(name) == s  # stable


@pytest.mark.parametrize("name", ODD_NAMES, ids=range(len(ODD_NAMES)))
def test_default_out_dir_is_strictly_inside_root(name, tmp_path):
    for root in (Path("out"), tmp_path / "out"):
        d = default_out_dir(name, root)
        assert d.parent == root and d.name == slug(name)
        resolved = (Path.cwd() / d).resolve()
        assert resolved.parent == (Path.cwd() / root).resolve()


def test_slug_examples():
    assert slug("paper-example") == "paper-example"
    assert slug("Bahn-über-Ösen") == "Bahn-uber-Osen"
    assert slug("../../x") == "x"
    assert slug("/abs/path") == "abs_path"
    assert slug("") == slug(".") == slug("..") == "problem"
    assert slug("CON") == "CON_" and slug("nul.txt") == "nul_.txt"
    assert slug("a\x00b") == slug("a\nb") == "a_b"
    assert default_out_dir("paper-example") == Path("out/paper-example")


def test_long_names_are_cut_with_a_hash():
    a, b = "x" * 5000, "x" * 4999 + "y"
    assert slug(a) != slug(b) and len(slug(a)) == len(slug(b)) == 64
    assert re.fullmatch(r"x{55}-[0-9a-f]{8}", slug(a))
    assert slug("y" * 64) == "y" * 64  # exactly max_len: kept whole
    assert re.fullmatch(r"y{55}-[0-9a-f]{8}", slug("y" * 65))
    assert len(slug("z" * 100, max_len=10)) == 10
    assert len(slug("CON." + "x" * 60)) <= 64
    with pytest.raises(ValueError):
        slug("x", max_len=5)


@settings(max_examples=200, deadline=None, derandomize=True)
@given(name=st.text(max_size=300), max_len=st.integers(10, 80))
def test_fuzz_slug(name, max_len):
    _safe_component(slug(name, max_len), max_len)
    assert default_out_dir(name).parent == Path("out")
