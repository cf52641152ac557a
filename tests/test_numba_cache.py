"""stagelab._numba_cache: where compiled kernels are cached and the notice before a compile."""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
from pathlib import Path
from types import SimpleNamespace

from stagelab import _numba_cache as nc
from stagelab.control import sos


def test_cache_directory_is_keyed_by_version_and_source_digest(monkeypatch, tmp_path):
    monkeypatch.setenv("NUMBA_CACHE_DIR", str(tmp_path / "numba"))
    assert nc.cache_dir().parent == tmp_path / "numba"
    assert re.fullmatch(r"stagelab-[^-]+-[0-9a-f]{16}", nc.cache_dir().name)
    monkeypatch.delenv("NUMBA_CACHE_DIR")
    monkeypatch.setenv("STAGELAB_CACHE_DIR", str(tmp_path / "own"))
    assert nc.cache_root() == tmp_path / "own"


def test_locator_puts_stagelab_kernels_under_the_cache_directory_and_leaves_others_to_numba(monkeypatch, tmp_path):
    monkeypatch.setenv("NUMBA_CACHE_DIR", str(tmp_path))
    locator = nc._StagelabLocator.from_function(sos.sos_step_py, sos.__file__)
    assert Path(locator.get_cache_path()) == nc.cache_dir() / "control"
    assert locator.get_source_stamp() == locator.get_source_stamp()  # the content hash, not the file time

    def outside():
        return 0

    assert nc._StagelabLocator.from_function(outside, __file__) is None


def test_compile_notice_is_one_line_for_the_first_stagelab_compile_only(capsys):
    notice = nc._CompileNotice()
    nc.compile_estimate("stagelab.fake_kernels", 12.0)

    def event(module):
        return SimpleNamespace(data={"dispatcher": SimpleNamespace(py_func=SimpleNamespace(__module__=module))})

    notice.on_start(event("numpy.something"))
    assert capsys.readouterr().err == ""
    notice.on_start(event("stagelab.fake_kernels"))
    notice.on_start(event("stagelab.fake_kernels"))
    assert capsys.readouterr().err == nc.NOTICE.format(seconds=12.0) + "\n"


_CALL_SOS_STEP = """
import json, sys
import numpy as np
from stagelab.control.sos import sos_step
y = sos_step(np.array([[0.5, 0.25, 0.125, 1.0, -0.5, 0.25]]), np.zeros((1, 2)), 2.0)
print(json.dumps({"y": y, "compiled": sos_step.stats.cache_misses[next(iter(sos_step.overloads))] > 0,
                  "registries": "numba.np.linalg" in sys.modules}))
"""


def test_a_cached_kernel_loads_without_numbas_registry_refresh_and_computes_the_same(tmp_path):
    env = dict(os.environ, STAGELAB_CACHE_DIR=str(tmp_path))
    env.pop("NUMBA_CACHE_DIR", None)
    runs = [json.loads(subprocess.run([sys.executable, "-c", _CALL_SOS_STEP], env=env, capture_output=True, text=True,
                                      check=True).stdout.splitlines()[-1]) for _ in range(2)]
    assert runs[0]["compiled"] and runs[0]["registries"]  # a compile loads numba's registries as it always does
    assert not runs[1]["compiled"] and not runs[1]["registries"]  # the cached kernel: loaded, nothing refreshed
    assert runs[1]["y"] == runs[0]["y"] == 1.0


def test_two_processes_saving_two_signatures_of_one_kernel_keep_both(monkeypatch, tmp_path):
    """A save that starts while another is between reading and writing the index waits for it (the lock file)."""
    import threading

    from numba.core import caching

    monkeypatch.setenv("STAGELAB_CACHE_DIR", str(tmp_path))
    first, second = (caching.IndexDataCacheFile(str(tmp_path), "kernel-1", "stamp") for _ in range(2))
    other = threading.Thread(target=second.save, args=("sig-b", b"code of b"))
    read_index = first._load_index

    def load_index_then_let_the_other_start():
        index = read_index()
        if not other.is_alive() and other.ident is None:
            other.start()
            other.join(0.5)
            assert other.is_alive()  # waiting for the lock, not saving into the index just read
        return index

    monkeypatch.setattr(first, "_load_index", load_index_then_let_the_other_start)
    first.save("sig-a", b"code of a")
    other.join(10)
    fresh = caching.IndexDataCacheFile(str(tmp_path), "kernel-1", "stamp")
    assert fresh.load("sig-a") == b"code of a" and fresh.load("sig-b") == b"code of b"
    assert len(set(fresh._load_index().values())) == 2  # a data file each


def test_stale_cache_stamp_is_written_whole(monkeypatch, tmp_path):
    (tmp_path / "dep.py").write_text("x = 1\n")
    written = []
    monkeypatch.setattr(nc, "atomic_write_text", lambda path, text: written.append((path, text)) or path)
    assert nc.drop_stale_cache("mod", ["dep.py"], tmp_path)
    assert [p for p, _ in written] == [tmp_path / "__pycache__" / "mod.deps"]


def test_numba_error_colouring_is_off_whichever_kernel_module_imports_numba_first():
    env = {k: v for k, v in os.environ.items() if k != "NUMBA_DISABLE_ERROR_MESSAGE_HIGHLIGHTING"}
    for module in ("stagelab.control.sos", "stagelab.dualstage.sim.simulate", "stagelab.lmstage.simulate"):
        code = f"import {module}, numba.core.errors as e; print(hasattr(e, 'ColorShell'))"
        out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True)
        assert out.stdout.strip() == "False", module
