"""CasADi functions compiled to C once and kept in a persistent on-disk cache.

CasADi evaluates an ``SX`` function in a virtual machine; the same function generated as C
and compiled runs several times faster (the paper's ``fast`` solve: the NLP's Hessian 0.51
-> 0.09 s, its Jacobian 0.28 -> 0.06 s). Compiling costs seconds, so a library is built
once per function (its serialised expression graph: the robot geometry is part of it),
CasADi version and compiler flags, and loaded from the cache by every later process.

A library holds one function: nothing differentiates a compiled one (the optimal NLP's
kernels come with their Jacobians and Hessians as functions of their own,
:mod:`hybrid_opt.planners._nlp_derivatives`). A manifest beside each library records its
file and digest. A library has one of two forms: CasADi's generated C, loaded as a CasADi
function (:func:`compiled`), or the *batch* form of :mod:`~hybrid_opt._runtime.batch_c`, a
loop over points called with numpy arrays (:func:`batched`: the timing stage's leg
derivatives, the sampled checks' legs and ratios, without CasADi's per-call conversions).

By default a library the cache lacks is compiled **in the background**: a detached process
of its own (:mod:`~hybrid_opt._runtime.kernel_worker`, at the lowest CPU priority, in a
process group of its own so that it outlives the command and its signals) builds it from the
function's serialised graph once the command has ended (or after ``HYBRID_OPT_COMPILE_WAIT``
seconds of a long one; at once where the last compile of that library died, as when a
container ends with its command), while the command goes on with the SX function. The first run
on an empty cache is then about as fast as the virtual machine, and every later run loads
the library. A job file per library, created exclusively and locked by the compile's
process until it ends, makes concurrent first runs (two terminals, batch workers) compile
each library once; a job whose lock is free (its process died) is replaced, and a compile
that failed is not tried again for a day (its reason noted beside the libraries).

Safety: a library is compiled under a temporary name in the cache folder and renamed into
place (atomic on one file system), and its manifest written after it, so concurrent
processes never load a half-written one; a library already loaded by another process is
never written over (a rebuilt one is a new file renamed into place). Without a C compiler
(or with ``HYBRID_OPT_COMPILE=0``, or a cache folder that cannot be written) the SX
function is used, after a one-line notice.

Environment
-----------
``HYBRID_OPT_QUICK_CC``
    The quick compiler (default ``tcc`` where it is on the PATH; ``0``, ``no``, ``off``,
    ``false``: none; see :func:`compiled`).
``HYBRID_OPT_COMPILE_WAIT``
    How long (s) a background compile waits for the command that asked for it to end
    before it starts beside it (default 30; :mod:`~hybrid_opt._runtime.kernel_worker`).
``HYBRID_OPT_CACHE``
    The cache folder (default ``$XDG_CACHE_HOME/hybrid_opt``, else ``~/.cache/hybrid_opt``).
``HYBRID_OPT_COMPILE``
    Unset or ``background``: compile in the background (above); ``now`` (also ``1``,
    ``yes``, ``on``, ``true``): compile in the command, which waits for it (the kernels are
    used from the first run: benchmarks, tests); ``0`` (``no``, ``off``, ``false``): never
    compile (the SX virtual machine throughout).
``CC``
    The C compiler (default ``gcc``, else ``cc``).
"""

from __future__ import annotations

import contextlib
import fcntl
import functools
import hashlib
import json
import logging
import os
import platform
import re
import shutil
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

import casadi as ca
import numpy as np

from hybrid_opt._runtime import batch_c
from hybrid_opt._runtime.atomic import replace_atomic, write_atomic
from hybrid_opt._runtime.batch_c import batch_flags, batch_source, entry_name
from hybrid_opt._runtime.batch_kernel import BatchKernel, load_batch
from hybrid_opt._runtime.forked import processors
from hybrid_opt._runtime.switches import switched_off

__all__ = [
    "CFLAGS",
    "FLAGS_FOR",
    "FORMS",
    "CompileStats",
    "batched",
    "build_job",
    "cache_dir",
    "compile_enabled",
    "compile_mode",
    "compiled",
    "mapped",
    "pending_jobs",
    "quick_compiler",
    "stats",
    "together",
    "vm_threads",
]

_LOG = logging.getLogger(__name__)

#: compiler flags: -O1 took about 4x longer to compile (7-9 s against ~2 s for the per-point
#: kernel) for a ~20 % faster Hessian (docs/performance.md): compiled without optimisation
CFLAGS = ("-O0", "-shared", "-fPIC")
#: functions compiled with other flags, by name: the ``fast`` objective's leg rates at -O1
#: (with their Jacobian and Hessian: the paper's ``fast`` plan 0.47-0.50 s against 0.55 s at
#: -O0, 5 runs each in one process, and no longer to compile: 2.0 against 2.3 s for all its
#: kernels). The point kernel's at -O1 gained another 0.05 s (0.45 s) for a compile three
#: times as long (6.5 s): left at -O0
_O1 = ("-O1", "-shared", "-fPIC")
FLAGS_FOR = {"leg_rates": _O1, "leg_rates_jac": _O1, "leg_rates_hess": _O1}


def vm_threads() -> int:
    """Threads for a function on CasADi's virtual machine: two where the process may run on
    two processors (the paper's ``fast`` solve 1.23 s -> 0.78 s of wall time with an empty
    cache, the same iterates: each point is evaluated alone)."""
    return min(2, processors())


def mapped(fn: ca.Function, n: int) -> ca.Function:
    """``fn`` mapped over ``n`` columns: on :func:`vm_threads` threads when it runs on the
    virtual machine (an SX function); serial when compiled (the threads' hand-over costs
    more than a compiled kernel's points: the paper's ``fast`` solve 0.40 -> 0.48 s). No
    columns: ``fn`` itself (CasADi maps no function over none)."""
    if n < 1:
        return fn
    threads = vm_threads() if fn.class_name() == "SXFunction" else 1
    return fn.map(n, "thread", threads) if threads > 1 else fn.map(n)


#: a library's forms: CasADi's generated C (:func:`compiled`), the batch loop (:func:`batched`)
FORMS = ("casadi", "batch")


def _flags(fn: ca.Function, form: str = "casadi") -> tuple[str, ...]:
    return batch_flags() if form == "batch" else FLAGS_FOR.get(fn.name(), CFLAGS)


def _stem(fn: ca.Function, form: str) -> str:
    """The start of the names of ``fn``'s library and manifest in ``form``."""
    return f"{fn.name()}_batch" if form == "batch" else fn.name()


#: a compile taking longer than this is abandoned (the SX function is used)
COMPILE_TIMEOUT_S = 300
#: the quick compiler's flags (it optimises nothing: none are needed)
QUICK_FLAGS = ("-shared", "-fPIC")
#: a quick compile taking longer than this is abandoned (s): it runs in the command, and
#: the largest kernel (13,820 instructions) takes tcc 0.02 s
QUICK_TIMEOUT_S = 5


@dataclass
class CompileStats:
    """What this process compiled, loaded and left to a background compile (benchmarks and
    tests read it)."""

    compiled: int = 0
    quick: int = 0
    loaded: int = 0
    compile_time_s: float = 0.0
    fallbacks: int = 0
    scheduled: int = 0


stats = CompileStats()
#: libraries this process loaded, by path: CasADi functions and batch kernels
_LOADED: dict[str, ca.Function | BatchKernel] = {}
_NOTICE = {"given": False}
#: function keys whose compile failed in this process (not tried again)
_FAILED: set[str] = set()
#: :func:`batched_later`'s kernels by the caller's place, with when each was last asked for
_LATER: dict[tuple, tuple[BatchKernel | None, float]] = {}
#: a kernel :func:`batched_later` did not have at hand is asked for again after this long (s)
RECHECK_S = 2.0
#: a temporary file or folder of a compile older than this (s) was left by a killed process
_STALE_S = 3600.0


def cache_dir() -> Path:
    """The cache folder (created on first use): ``$HYBRID_OPT_CACHE``, else
    ``$XDG_CACHE_HOME/hybrid_opt`` (an absolute one, as the XDG specification asks), else
    ``~/.cache/hybrid_opt``, else (no home) a folder of this user's in the temporary one."""
    env = os.environ.get("HYBRID_OPT_CACHE")
    if env:
        return Path(env)
    xdg = os.environ.get("XDG_CACHE_HOME", "")
    if xdg and os.path.isabs(xdg):
        return Path(xdg) / "hybrid_opt"
    home = os.environ.get("HOME") or ""
    if home and os.path.isabs(home):
        return Path(home) / ".cache" / "hybrid_opt"
    return Path(tempfile.gettempdir()) / f"hybrid_opt-cache-{os.getuid()}"


def _compiler() -> str | None:
    cc = os.environ.get("CC") or "gcc"
    return shutil.which(cc) or shutil.which("cc")


#: set once the quick compiler hung or said nothing: not asked again in this process
_QUICK_OFF = {"off": False}


def quick_compiler() -> str | None:
    """The compiler that builds a missing library in the command itself, fast enough for it
    (the Tiny C Compiler built the paper's ``fast`` NLP kernels in 0.08 s against gcc -O0's
    1.6 s, its code within 10 % of gcc's): ``HYBRID_OPT_QUICK_CC`` (off with ``0``, ``no``,
    ``off``, ``false``), else ``tcc`` on the PATH, else None. Used only in background mode,
    and only where gcc (or ``$CC``) is there for the optimised libraries."""
    if switched_off("HYBRID_OPT_QUICK_CC") or _QUICK_OFF["off"]:
        return None
    name = os.environ.get("HYBRID_OPT_QUICK_CC", "").strip() or "tcc"
    return shutil.which(name)


#: ``HYBRID_OPT_COMPILE`` values that compile in the command (it waits for the compile)
NOW = ("now", "1", "yes", "on", "true")


def compile_mode() -> str:
    """``"background"`` (the default), ``"now"`` or ``"off"``, from ``HYBRID_OPT_COMPILE``
    (see the module) and whether a C compiler is on the PATH (the first time it is not, a
    one-line notice says so)."""
    if switched_off("HYBRID_OPT_COMPILE"):
        return "off"
    if _compiler() is None:
        _notice("no C compiler found (set CC): CasADi's virtual machine is used (slower)")
        return "off"
    value = os.environ.get("HYBRID_OPT_COMPILE", "").strip().lower()
    return "now" if value in NOW else "background"


def compile_enabled() -> bool:
    """Whether functions are compiled (now or in the background): :func:`compile_mode`."""
    return compile_mode() != "off"


def _notice(message: str) -> None:
    if not _NOTICE["given"]:
        _NOTICE["given"] = True
        _LOG.warning("hybrid_opt: %s", message)


@functools.lru_cache(maxsize=4)
def _compiler_id(cc: str, timeout: float = 30.0) -> str:
    """The compiler's first ``--version`` line (part of a library's key); empty when it
    says nothing within ``timeout`` s."""
    try:
        out = subprocess.run([cc, "--version"], capture_output=True, text=True, timeout=timeout)
        return (out.stdout.splitlines() or [""])[0]
    except (OSError, subprocess.SubprocessError):
        return ""


def _function_key(
    fn: ca.Function, text: str | None = None, form: str = "casadi", quick: str | None = None
) -> str:
    """A digest of what a library depends on: the function's serialised expression graph
    (the robot geometry is in it), CasADi's version, the flags, the compiler (``quick``'s
    where given), the machine (a cache on a home folder shared between machines of other
    kinds stays right), the form."""
    h = hashlib.sha256()
    h.update((fn.serialize() if text is None else text).encode())
    cc = quick or _compiler() or ""
    flags = QUICK_FLAGS if quick else _flags(fn, form)
    ident = _compiler_id(cc, QUICK_TIMEOUT_S) if quick else _compiler_id(cc)
    for part in (ca.__version__, " ".join(flags), ident, platform.machine()):
        h.update(b"\0" + part.encode())
    h.update(sys.platform.encode())
    if form != "casadi":  # CasADi's form: the digest of graph, versions and tools alone
        h.update(b"\0" + form.encode() + b"\0" + _emitter_digest().encode())
    return h.hexdigest()[:24]


@functools.lru_cache(maxsize=1)
def _emitter_digest() -> str:
    """A digest of the batch emitter's own source: a library it wrote before a change of it
    is not taken for one it writes now (CasADi's form has CasADi's version for that)."""
    return hashlib.sha256(Path(batch_c.__file__).read_bytes()).hexdigest()[:16]


def _read_manifest(path: Path) -> dict:
    try:
        data = json.loads(path.read_text())
        if isinstance(data, dict) and isinstance(data.get("library"), str):
            return data
    except (OSError, ValueError):
        pass
    return {"library": None}


def _digest(path: Path) -> str | None:
    try:
        return hashlib.sha256(path.read_bytes()).hexdigest()
    except OSError:
        return None


def _load(
    fn: ca.Function, library: Path, form: str, quick: bool = False
) -> ca.Function | BatchKernel:
    """The library's function (``RuntimeError`` or ``OSError`` when it cannot be loaded); a
    batch kernel says whether the quick compiler built it."""
    key = str(library)
    if key not in _LOADED:
        _LOADED[key] = (
            load_batch(library, fn, quick=quick) if form == "batch" else ca.external(fn.name(), key)
        )
        stats.loaded += 1
    return _LOADED[key]


def _clean_stale(folder: Path) -> None:
    """Remove the temporary files and folders a killed compile left (older than an hour);
    job files (a compile may wait an hour for its command) and failure notes (kept a day)
    are not temporary."""
    now = time.time()
    for p in folder.glob(".*"):
        if p.name.startswith((".job-", ".failed-")):
            continue
        try:
            if now - p.stat().st_mtime > _STALE_S:
                if p.is_dir():
                    shutil.rmtree(p, ignore_errors=True)
                else:
                    p.unlink(missing_ok=True)
        except OSError:
            pass


def _build(
    fn: ca.Function,
    target: Path,
    timeout: float = COMPILE_TIMEOUT_S,
    form: str = "casadi",
    quick: str | None = None,
) -> None:
    """Generate C for ``fn`` in ``form`` and compile it to ``target`` (with the compiler
    ``quick`` and :data:`QUICK_FLAGS` where given) through a temporary file in the same
    folder, renamed into place; the compiler is stopped after ``timeout`` s.
    ``UnsupportedOperation`` (a ``ValueError``) for a batch form the emitter cannot write."""
    t0 = time.perf_counter()
    _clean_stale(target.parent)
    cc = quick or _compiler()
    if cc is None:
        raise OSError("no C compiler")
    with tempfile.TemporaryDirectory(dir=target.parent, prefix=".build-") as tmp:
        if form == "batch":  # arrays for the quick compiler: it has no vector extensions
            source = Path(tmp) / f"{fn.name()}_batch.c"
            write_atomic(source, batch_source(fn, entry_name(fn), vector=quick is None))
        else:
            gen = ca.CodeGenerator(f"{fn.name()}.c", {"with_header": False})
            gen.add(fn)
            source = Path(gen.generate(tmp + os.sep))
        lib = Path(tmp) / (target.name + ".part")
        flags = QUICK_FLAGS if quick else _flags(fn, form)
        subprocess.run(
            [cc, *flags, str(source), "-o", str(lib), "-lm"],
            check=True,
            capture_output=True,
            timeout=timeout,
        )
        replace_atomic(lib, target)
    if quick:
        stats.quick += 1
    else:
        stats.compiled += 1
    stats.compile_time_s += time.perf_counter() - t0


def compiled(fn: ca.Function) -> ca.Function | None:
    """The compiled form of an SX function, from the cache or compiled now (or scheduled:
    :func:`compile_mode`); None when it is not at hand (no compiler, compiling turned off, a
    compile under way or failed: the caller keeps the SX function).

    A library the cache lacks in background mode is built at once by the quick compiler
    (:func:`quick_compiler`, where there is one) into a library of its own key, used by
    this command and by later ones until the optimised one is in: the first run is then
    about as fast as the next. Both give the virtual machine's numbers (no fused
    multiply-add, the same operations in the same order).

    Parameters
    ----------
    fn : casadi.Function
        An SX function (its name names the library).
    """
    return _at_hand(fn, "casadi", now=False)


def batched(fn: ca.Function, *, now: bool = False, quick: bool = True) -> BatchKernel | None:
    """The batch form of an SX function of dense vectors (:mod:`~hybrid_opt._runtime.batch_c`:
    called with arrays (n, size), one row a point, no CasADi conversions), from the cache or
    compiled now (``now``, or :func:`compile_mode` ``now``) or scheduled in the background;
    None when it is not at hand (as :func:`compiled`, and for a function the emitter cannot
    write: the caller evaluates otherwise). Its results are the virtual machine's: the same
    IEEE operations in the same order, without fused multiply-add. ``quick=False``: not the
    quick compiler's library meanwhile (None instead), for a function whose quick form is
    slower than the caller's own evaluation (a large interval program: tcc's plain doubles
    took 93 us a box where numpy takes 10).
    """
    return _at_hand(fn, "batch", now=now, quick=quick)


def batched_later(place: tuple, make, ask: bool = True) -> BatchKernel | None:
    """For a caller with an evaluation of its own meanwhile (numpy): the batch kernel of the
    SX function ``make()`` builds, without the quick compiler's library, looked up once per
    process and ``place`` (the caller's key: give it the cache folder) and, while none is at
    hand (a background compile under way), again every :data:`RECHECK_S` s, so that a long
    command takes up the library its compile put in place.

    Parameters
    ----------
    place : tuple
        What identifies the function for the caller.
    make : callable
        ``() -> casadi.Function``, called only when the kernel is looked up.
    ask : bool
        False: only a kernel this process has (no first lookup).
    """
    kernel, checked = _LATER.get(place, (None, -np.inf))
    if kernel is None and (ask or place in _LATER) and time.monotonic() - checked >= RECHECK_S:
        kernel = batched(make(), quick=False) if compile_enabled() else None
        _LATER[place] = (kernel, time.monotonic())
    return kernel


def remembered(name: str, parts, build) -> ca.Function:
    """An SX function built once per machine: ``build()``'s, kept serialised in the cache
    folder under a digest of ``parts`` (everything it depends on: the sources that write
    it, a robot's digest...) and CasADi's version, and read back by later processes (13 ms
    against 160 ms to build the workspace proofs' largest program). The file's first line is
    the SHA-256 of the rest: a file that does not match it (truncated, damaged) is not
    deserialised. Where the folder cannot be read or written, the file does not match, or it
    does not read back as a function named ``name``, the function is built (and the file
    written again). ``parts`` None: nothing to key the file on, built.

    Parameters
    ----------
    name : str
        The function's name (and the file's).
    parts : iterable of bytes or str, or None
    build : callable
        ``() -> casadi.Function``.
    """
    if parts is None:
        return build()
    h = hashlib.sha256(ca.__version__.encode())
    for part in parts:
        h.update(part if isinstance(part, bytes) else part.encode())
        h.update(b"\0")
    path = cache_dir() / f"{name}-{h.hexdigest()[:24]}.casadi"
    try:
        check, _, text = path.read_text(encoding="ascii").partition("\n")
        if check == hashlib.sha256(text.encode()).hexdigest():
            fn = ca.Function.deserialize(text)
            if fn.name() == name:
                return fn
    except (OSError, RuntimeError, ValueError):
        pass  # none there yet (or unreadable): built below
    fn = build()
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        text = fn.serialize()
        write_atomic(path, hashlib.sha256(text.encode()).hexdigest() + "\n" + text)
    except OSError:
        pass
    return fn


def _at_hand(
    fn: ca.Function, form: str, now: bool, quick: bool = True
) -> ca.Function | BatchKernel | None:
    """:func:`compiled` and :func:`batched`: ``fn``'s library in ``form``, loaded (the quick
    compiler's meanwhile only with ``quick``)."""
    if not compile_enabled():
        return None
    text = fn.serialize()  # the key's, and a background compile's
    key = _function_key(fn, text, form)
    if key in _FAILED:
        return None
    stem = _stem(fn, form)
    try:
        folder = cache_dir()
        folder.mkdir(parents=True, exist_ok=True)
        manifest_path = folder / f"{stem}-{key}.json"
        found = _from_cache(fn, manifest_path, form)
        if found is not None:
            return found
        target = folder / f"{stem}-{key}.so"
        if compile_mode() == "background" and not now:
            if form == "batch":  # one the emitter cannot write is not scheduled (a ValueError)
                batch_source(fn, entry_name(fn))
            failed = _failed_before(target)
            if failed is not None:  # not retried; the quick library if there is one
                fast = _quick(fn, text, folder, form) if quick else None
                instead = (
                    "the quick compiler's library"
                    if fast is not None
                    else "CasADi's virtual machine"
                    if form == "casadi"
                    else "its uncompiled form"
                )
                _notice(f"compiling {stem} failed in the background ({failed}): {instead} is used")
                return fast
            _schedule(text, fn.name(), target, manifest_path, key, form)
            # the quick compiler's library (the SX function without one) until it is in place
            return _quick(fn, text, folder, form) if quick else None
        _build(fn, target, form=form)
        _write_manifest(manifest_path, target)
        return _load(fn, target, form)
    except (OSError, subprocess.SubprocessError, RuntimeError, ValueError) as exc:
        stats.fallbacks += 1
        _FAILED.add(key)
        fallback = "CasADi's virtual machine" if form == "casadi" else "its uncompiled form"
        _notice(f"compiling {stem} failed ({_first_line(exc)}): {fallback} is used")
        return None


def _from_cache(fn: ca.Function, manifest_path: Path, form: str, quick: bool = False):
    """The library ``manifest_path`` records, loaded (or as this process loaded it), or None
    when there is none to load. A library that is not the one compiled (truncated, say:
    loading it could crash the process) or that does not load is removed, to be rebuilt; one
    this process has loaded was checked then."""
    manifest = _read_manifest(manifest_path)
    if not manifest["library"]:
        return None
    library = manifest_path.parent / str(manifest["library"])
    if not library.is_file():
        return None
    if str(library) in _LOADED:
        return _LOADED[str(library)]
    if _digest(library) == manifest.get("sha256"):
        try:
            return _load(fn, library, form, quick=quick)
        except (RuntimeError, OSError) as exc:  # not loadable: rebuilt once
            _notice(f"loading {library.name} failed ({_first_line(exc)}): rebuilt")
    library.unlink(missing_ok=True)
    return None


#: quick-compiler keys that failed in this process (not tried again)
_QUICK_FAILED: set[str] = set()


def _quick(fn: ca.Function, text: str, folder: Path, form: str):
    """``fn``'s library in ``form`` by the quick compiler: from the cache, else built now and
    checked against the virtual machine (:func:`_agrees`); None without a quick compiler or
    when its build fails or disagrees (noticed once; the caller keeps its other path)."""
    cc = quick_compiler()
    if cc is None:
        return None
    if not _compiler_id(cc, QUICK_TIMEOUT_S):  # hung or says nothing: not a compiler to use
        _QUICK_OFF["off"] = True
        _notice(f"the quick compiler {cc} gives no version within {QUICK_TIMEOUT_S:g} s: not used")
        return None
    key = _function_key(fn, text, form, quick=cc)
    if key in _QUICK_FAILED:
        return None
    stem = _stem(fn, form)
    manifest_path = folder / f"{stem}-{key}.json"
    try:
        found = _from_cache(fn, manifest_path, form, quick=True)
        if found is not None:
            return found
        target = folder / f"{stem}-{key}.so"
        _build(fn, target, timeout=QUICK_TIMEOUT_S, form=form, quick=cc)
        built = _load(fn, target, form, quick=True)
        if not _agrees(fn, built, form):
            _LOADED.pop(str(target), None)
            target.unlink(missing_ok=True)
            raise RuntimeError("its library disagrees with the virtual machine")
        _write_manifest(manifest_path, target)
        return built
    except (OSError, subprocess.SubprocessError, RuntimeError, ValueError) as exc:
        _QUICK_FAILED.add(key)
        if isinstance(exc, subprocess.TimeoutExpired):  # a compiler that hangs: no more of it
            _QUICK_OFF["off"] = True
        _notice(f"the quick compiler failed on {stem} ({_first_line(exc)}): not used")
        return None


def _drop_quick(fn: ca.Function, text: str, form: str, folder: Path) -> None:
    """Remove the quick compiler's library of ``fn`` and its manifest once the optimised one
    is in: no process looks it up again (a process that loaded it keeps its mapping)."""
    cc = quick_compiler()
    if cc is None or not _compiler_id(cc, QUICK_TIMEOUT_S):
        return
    stem = f"{_stem(fn, form)}-{_function_key(fn, text, form, quick=cc)}"
    for suffix in (".json", ".so"):
        with contextlib.suppress(OSError):
            (folder / f"{stem}{suffix}").unlink(missing_ok=True)


#: points at which a quick library is checked against the virtual machine
_CHECK_POINTS = 3


def _agrees(fn: ca.Function, built, form: str) -> bool:
    """Whether a newly built library gives the virtual machine's numbers exactly (nan where
    it gives nan) at :data:`_CHECK_POINTS` pseudo-random points: a safeguard against a
    compiler that miscompiles, at microseconds a point."""
    rng = np.random.default_rng(20261222)
    for _ in range(_CHECK_POINTS):
        args = [
            ca.DM(fn.sparsity_in(k), rng.uniform(-1.0, 1.0, fn.nnz_in(k))) for k in range(fn.n_in())
        ]
        if form == "batch":
            got = built(*[np.asarray(a).reshape(1, -1) for a in args])
        else:
            got = _listed(built(*args))
        want = _listed(fn(*args))
        if not all(
            np.array_equal(np.asarray(g).ravel(), np.asarray(w).ravel(), equal_nan=True)
            for g, w in zip(got, want, strict=True)
        ):
            return False
    return True


def _listed(out) -> list:
    """A CasADi call's outputs as a list (one output comes back alone)."""
    return list(out) if isinstance(out, list | tuple) else [out]


def _write_manifest(manifest_path: Path, target: Path) -> None:
    record = {
        "library": target.name,
        "sha256": _digest(target),
        "casadi": ca.__version__,
    }
    write_atomic(manifest_path, json.dumps(record))


#: the wall time a background compile may take (s): it runs on idle processor time only, so
#: it may wait long on a busy machine; its CPU time is capped at :data:`COMPILE_TIMEOUT_S`
BACKGROUND_TIMEOUT_S = 3600
#: how long a failed background compile is not tried again (s)
FAILED_RETRY_S = 86400.0
#: the names a job may give its library and manifest (plain names in the cache folder)
_LIBRARY_NAME = re.compile(r"^[A-Za-z0-9_]+-[0-9a-f]{24}\.so$")
_MANIFEST_NAME = re.compile(r"^[A-Za-z0-9_]+-[0-9a-f]{24}\.json$")


def _job_path(target: Path) -> Path:
    return target.parent / f".job-{target.stem}.json"


def _failed_path(target: Path) -> Path:
    return target.parent / f".failed-{target.stem}.txt"


def pending_jobs(folder: Path | None = None) -> list[Path]:
    """The background compiles not finished yet in the cache folder: their job files whose
    lock a live process holds (the file of a compile that died is not one: the next run
    that needs its library replaces it)."""
    folder = cache_dir() if folder is None else Path(folder)
    try:
        jobs = sorted(folder.glob(".job-*.json"))
    except OSError:
        return []
    return [job for job in jobs if _lock_state(job) == "held"]


def _lock_state(job: Path) -> str:
    """``held`` (a live process holds the job file's lock; also when it cannot be told),
    ``free`` (its compile died) or ``gone`` (no such file)."""
    try:
        fd = os.open(job, os.O_RDONLY | os.O_NOFOLLOW | os.O_CLOEXEC)
    except FileNotFoundError:
        return "gone"
    except OSError:
        return "held"
    try:
        fcntl.flock(fd, fcntl.LOCK_SH | fcntl.LOCK_NB)
    except BlockingIOError:
        return "held"
    finally:
        os.close(fd)
    return "free"


def _open_job(job: Path) -> tuple[int, bool] | None:
    """A new job file, created exclusively and locked (the lock is the compile's: its process
    holds it to the end), and whether it replaced one; None when a live compile holds one. A
    job file whose lock is free belongs to a compile that died: it is replaced."""
    flags = os.O_WRONLY | os.O_CREAT | os.O_EXCL | os.O_NOFOLLOW | os.O_CLOEXEC
    replaced = False
    for _ in range(2):
        try:
            fd = os.open(job, flags, 0o600)
        except FileExistsError:
            state = _lock_state(job)
            if state == "held":
                return None  # a live compile holds it
            if state == "free":
                job.unlink(missing_ok=True)  # its compile died: replaced
                replaced = True
            continue  # gone meanwhile, or replaced: try to create it again
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:  # taken by another between create and lock: theirs
            os.close(fd)
            return None
        return fd, replaced
    return None


#: the jobs of a :func:`together` block, spawned when it ends; None outside one
_BATCH: list | None = None


@contextlib.contextmanager
def together():
    """The background compiles scheduled inside the block go to one process, started when
    the block ends (an NLP's kernels: one interpreter's start instead of six)."""
    global _BATCH
    if _BATCH is not None:  # nested: the outer block spawns
        yield
        return
    _BATCH = []
    try:
        yield
    finally:
        jobs, _BATCH = _BATCH, None
        if jobs:
            try:
                _spawn(jobs)
            except OSError as exc:  # the SX functions stay, as for one compile that fails
                stats.fallbacks += 1
                _FAILED.update(key for *_, key in jobs)
                _notice(f"a background compile failed to start ({_first_line(exc)})")


def _schedule(
    text: str, name: str, target: Path, manifest_path: Path, key: str, form: str = "casadi"
) -> None:
    """Leave the compile of ``target`` to a background process: a job file (the function's
    serialised graph ``text``, where the library and its manifest go)
    created exclusively and locked, the lock handed to the compile's process (which holds it
    until it ends), so that only one process compiles a library at a time and a compile that
    died is noticed by the next process that needs its library."""
    opened = _open_job(_job_path(target))
    if opened is None:
        return  # another process compiles it
    fd, replaced = opened
    job = _job_path(target)
    body = json.dumps(
        {
            "function": text,
            "name": name,
            "form": form,
            "target": target.name,
            "manifest": manifest_path.name,
        }
    )
    try:
        os.write(fd, body.encode())
    except BaseException:
        job.unlink(missing_ok=True)
        os.close(fd)
        raise
    stats.scheduled += 1
    if _BATCH is not None:
        _BATCH.append((job, fd, replaced, key))
    else:
        _spawn([(job, fd, replaced, key)])


def _spawn(jobs: list[tuple[Path, int, bool, str]]) -> None:
    """Start the compiles' process (:mod:`~hybrid_opt._runtime.kernel_worker`) for the
    ``jobs`` (job file, its locked descriptor: handed over, whether it replaced a dead
    one, the function's key) of one cache folder. It waits for this command to end, unless
    a job replaced one whose compile died: a process killed with its command (a container's
    or a CI job's end) would never compile if it always waited, so that one starts at once."""
    try:
        died_before = any(replaced for _, _, replaced, _ in jobs)
        # the command's process group: compiled once it has ended; 0: at once
        args = ["0" if died_before else str(max(os.getpgrp(), 0))]
        for job, fd, *_ in jobs:
            os.set_inheritable(fd, True)
            args += [str(job), str(fd)]
        devnull = os.devnull
        os.posix_spawn(
            sys.executable,
            [sys.executable, "-m", "hybrid_opt._runtime.kernel_worker", *args],
            {**os.environ, "HYBRID_OPT_CACHE": str(jobs[0][0].parent)},
            file_actions=[
                (os.POSIX_SPAWN_OPEN, 0, devnull, os.O_RDONLY, 0),
                (os.POSIX_SPAWN_OPEN, 1, devnull, os.O_WRONLY, 0),
                (os.POSIX_SPAWN_OPEN, 2, devnull, os.O_WRONLY, 0),
            ],
            # a process group of its own: the terminal's Ctrl-C and hangup go to the
            # command's group, not to it (it ignores them too); not a session of its own,
            # which would give it a scheduling group (autogroup) of its own and an equal
            # share of the CPU whatever its nice value
            setpgroup=0,
        )
    except BaseException:
        for job, *_ in jobs:
            job.unlink(missing_ok=True)
        stats.scheduled -= len(jobs)
        raise
    finally:
        for _, fd, *_ in jobs:
            os.close(fd)  # the compile's process holds its own copy of each lock


def _failed_before(target: Path) -> str | None:
    """The reason a background compile of ``target`` failed, when it did within
    :data:`FAILED_RETRY_S` (not tried again until then), else None."""
    marker = _failed_path(target)
    try:
        if time.time() - marker.lstat().st_mtime > FAILED_RETRY_S:
            return None
        return marker.read_text()[:200].strip() or "unknown error"
    except OSError:
        return None


def build_job(job: Path, lock_fd: int | None = None) -> Path:
    """Carry out a background compile (:mod:`~hybrid_opt._runtime.kernel_worker`): build the
    job's library and write its manifest, then remove the job file, while holding its lock
    (``lock_fd``, handed over by the process that scheduled it). A build that fails leaves a
    ``.failed-*`` note with its first line (no process tries again for
    :data:`FAILED_RETRY_S`). Returns the library's path.

    Raises
    ------
    OSError, ValueError, RuntimeError, subprocess.SubprocessError
        The job cannot be read, names a file it may not, or the compile failed.
    """
    job = Path(job)
    folder = job.parent
    target = None
    try:
        if lock_fd is not None:
            fcntl.flock(lock_fd, fcntl.LOCK_EX)  # held already: a no-op that checks it
        spec = json.loads(job.read_text())
        if not (
            isinstance(spec.get("target"), str)
            and _LIBRARY_NAME.match(spec["target"])
            and isinstance(spec.get("manifest"), str)
            and _MANIFEST_NAME.match(spec["manifest"])
        ):
            raise ValueError(f"{job.name}: not a job of the kernel cache")
        form = spec.get("form", "casadi")  # a job that names no form: CasADi's
        if form not in FORMS:
            raise ValueError(f"{job.name}: no library form {form!r}")
        target = folder / spec["target"]
        fn = ca.Function.deserialize(spec["function"])
        if not target.name.startswith(f"{_stem(fn, form)}-"):  # named for another form or function
            raise ValueError(f"{job.name}: {target.name} is not a {form} library of {fn.name()}")
        if not target.is_file():
            _build(fn, target, timeout=BACKGROUND_TIMEOUT_S, form=form)
        _write_manifest(folder / spec["manifest"], target)
        _drop_quick(fn, spec["function"], form, folder)
        return target
    except Exception as exc:
        if target is not None:
            try:
                write_atomic(_failed_path(target), _first_line(exc) + "\n")
            except OSError:
                pass
        raise
    finally:
        job.unlink(missing_ok=True)  # under its lock: nobody else replaced it


def _first_line(exc: BaseException) -> str:
    """The informative line of an error: CasADi's last (``dlerror``'s message), else the
    first; the type's name when it says nothing."""
    lines = [ln.strip() for ln in str(exc).splitlines() if ln.strip()]
    if isinstance(exc, subprocess.CalledProcessError) and exc.stderr:
        err = exc.stderr.decode(errors="replace") if isinstance(exc.stderr, bytes) else exc.stderr
        lines = [ln.strip() for ln in err.splitlines() if ln.strip()] or lines
    if not lines:
        return type(exc).__name__
    return (lines[-1] if isinstance(exc, RuntimeError) else lines[0])[:200]
