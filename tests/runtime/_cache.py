"""A fresh kernel cache for one test: its own folder, a compile mode, and the cache
module's per-process state reset (counts, loaded libraries, notices, failures)."""

from __future__ import annotations

import casadi as ca

from hybrid_opt._runtime import kernel_cache as cmod


def fresh_cache(tmp_path, monkeypatch, mode: str):
    """The folder of an empty cache used with ``HYBRID_OPT_COMPILE=mode``."""
    folder = tmp_path / "cache"
    monkeypatch.setenv("HYBRID_OPT_CACHE", str(folder))
    monkeypatch.setenv("HYBRID_OPT_COMPILE", mode)
    # a background compile starts at once: the tests' process group (pytest's) lives on
    monkeypatch.setenv("HYBRID_OPT_COMPILE_WAIT", "0")
    # no quick compiler (tcc) unless a test asks for one: these tests follow the background
    monkeypatch.setenv("HYBRID_OPT_QUICK_CC", "0")
    monkeypatch.setattr(cmod, "stats", cmod.CompileStats())
    monkeypatch.setattr(cmod, "_LOADED", {})
    monkeypatch.setattr(cmod, "_NOTICE", {"given": False})
    monkeypatch.setattr(cmod, "_FAILED", set())
    monkeypatch.setattr(cmod, "_QUICK_FAILED", set())
    monkeypatch.setattr(cmod, "_QUICK_OFF", {"off": False})
    return folder


def small_function(scale: float = 2.0) -> ca.Function:
    """A small SX function of 3 inputs and 2 outputs, named ``kernel``."""
    x = ca.SX.sym("x", 3)
    y = ca.vertcat(ca.sin(x[0]) * x[1] * scale, ca.sqrt(x[2] ** 2 + 1.0) + x[0] * x[2])
    return ca.Function("kernel", [x], [y])
