"""The machine-code toolchain: flags read from NGSolve's scripts, a precompiled header GCC uses.

The flag capture runs stand-in scripts (no compiler).  The header check asks GCC itself: with
``-H`` it lists every header it reads and marks a precompiled header it *uses* with ``!``
(GCC manual, -H), so the assertion fails if the header was built with other flags or is
stale.  It builds the header on first use (~14 s, in the user cache directory).
"""
import shutil
import subprocess

import pytest

from ngcart.solver import jit_toolchain as jt


def _script(path, text):
    path.write_text("#!/bin/sh\n" + text)
    path.chmod(0o755)
    return str(path)


@pytest.fixture
def fake_compiler(tmp_path):
    bindir = tmp_path / "bin"
    bindir.mkdir()
    _script(bindir / "c++", "exit 0\n")
    return bindir


def test_flags_are_read_from_the_script(tmp_path, fake_compiler):
    script = _script(tmp_path / "ngscxx", 'FLAGS="-O3 -DA=1"\nc++ $FLAGS "-I/dir with space" $*\n')
    compiler, flags = jt.capture_flags(script, env_path=str(fake_compiler))
    assert compiler == str(fake_compiler / "c++")
    assert flags == ["-O3", "-DA=1", "-I/dir with space"]


def test_a_script_that_bypasses_path_is_not_wrapped(tmp_path, fake_compiler):
    script = _script(tmp_path / "ngscxx", f"{fake_compiler / 'c++'} -O3 $*\n")
    assert jt.capture_flags(script, env_path=str(fake_compiler)) is None


def test_disabled_by_the_environment(monkeypatch):
    monkeypatch.setattr(jt, "_state", {})
    monkeypatch.setenv("NGCART_JIT_PCH", "0")
    assert jt.toolchain() is None
    with jt.compiler_on_path() as tools:
        assert tools is None


@pytest.mark.skipif(shutil.which("ngscxx") is None, reason="NGSolve's compiler script not on PATH")
def test_gcc_uses_the_precompiled_header(tmp_path):
    tools = jt.toolchain()
    assert tools is not None, "the toolchain could not be set up (see the warning)"
    src = tmp_path / "probe.cpp"
    src.write_text("".join(f"#include<{h}>\n" for h in jt.HEADERS) + "int probe() { return 1; }\n")
    run = subprocess.run([str(tools / "ngscxx"), "-H", "-fsyntax-only", str(src)],
                         capture_output=True, text=True, cwd=tmp_path, timeout=300)
    assert run.returncode == 0, run.stderr[-2000:]
    used = [line for line in run.stderr.splitlines() if line.startswith("! ")]
    assert used and used[0].endswith(jt.PCH_NAME + ".gch"), run.stderr[:2000]


def test_only_stale_toolchains_are_pruned(tmp_path):
    import os
    import time
    dirs = {name: tmp_path / name for name in ("current", "recent", "stale")}
    for d in dirs.values():
        d.mkdir()
        (d / "ngscxx").write_text("#!/bin/sh\n")
    old = time.time() - (jt.STALE_DAYS + 1) * 86400
    os.utime(dirs["stale"] / "ngscxx", (old, old))
    os.utime(dirs["current"] / "ngscxx", (old, old))     # the one in use is kept whatever its age
    jt._prune(tmp_path, keep=dirs["current"])
    assert sorted(p.name for p in tmp_path.iterdir()) == ["current", "recent"]
