"""Faults from outside the model: implausible coefficients, bad names, oversized batches, closed pipes, signals.

Each ends in one ``error:`` line naming the key or option (or, for a closed
pipe, quietly), with its exit code, and leaves every existing file as it was.
"""

import errno
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from typer.testing import CliRunner

from stagelab import dualstage, fileio, lmstage
from stagelab.cli import app
from stagelab.config import load_stage
from stagelab.dualstage.control.spec import read_controller
from stagelab.errors import StageConfigError
from stagelab.sweep import store

runner = CliRunner()
USER = Path(__file__).resolve().parent / "data" / "user-1x2m-430kg.toml"


def _line(result, code: int = 2) -> str:
    assert result.exit_code == code, result.output
    lines = [ln for ln in result.output.splitlines() if ln.strip()]
    assert len(lines) == 1 and lines[0].startswith("error: ") and "Traceback" not in result.output, result.output
    return lines[0]


@pytest.mark.parametrize("args, words", [
    (["yaw", "cho2022-no4", "--mu", "1e3"], "--mu: expected a friction coefficient in [0, 1], got 1000"),
    (["yaw", "cho2022-no4", "--set", "friction.mu=3"], "friction.mu: expected at most 1, got 3"),
    (["sweep", "cho2022-no4", "--grid", "mu=0.1,1.5", "--out", "s.nc"], "'1.5' is above the maximum 1 of mu"),
])
def test_a_friction_coefficient_above_one_is_refused_before_any_simulation(args, words, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert words in _line(runner.invoke(app, args))
    assert not (tmp_path / "s.nc").exists()


@pytest.mark.parametrize("old, new, words", [
    ('name = "rail 1"', 'name = ""', "rails[0].name: expected a rail name, got an empty string"),
    ('name = "rail 2"', 'name = "rail 1"', "rails[1].name: duplicate rail name 'rail 1'"),
    ('name = "1"\n', 'name = " "\n', "rails[0].blocks[0].name: expected a block name"),
    ('name = "balancing weight"', 'name = ""', "platform.point_masses[0].name: expected a point mass name"),
    ('name = "balancing weight"', 'name = "cm"', "duplicate point mass name 'cm' (cm, centre, drive name points"),
])
def test_blank_and_duplicate_names_in_a_stage_file_are_refused(old, new, words, tmp_path):
    text = USER.read_text(encoding="utf-8")
    assert old in text
    path = tmp_path / "named.toml"
    path.write_text(text.replace(old, new, 1), encoding="utf-8")
    with pytest.raises(StageConfigError) as info:
        lmstage.load(str(path))
    assert words in str(info.value)


def test_two_point_masses_of_one_name_are_refused(tmp_path):
    text = USER.read_text(encoding="utf-8")
    extra = '\n[[platform.point_masses]]\nname = "balancing weight"\nmass = "1 kg"\nx = "0 m"\ny = "0 m"\n'
    path = tmp_path / "twice.toml"
    path.write_text(text.replace("\n[drive]", extra + "\n[drive]", 1), encoding="utf-8")
    with pytest.raises(StageConfigError, match=r"point_masses\[1\]\.name: duplicate point mass name"):
        lmstage.load(str(path))


@pytest.mark.parametrize("stroke, mass, words", [
    ("-1", "10 kg", "--stroke: '-1' does not fit on the platform: a mass on it travels at most its width 0.895 m"),
    ("-3 m:3 m", "10 kg", "does not fit on the platform"),
    ("-0.4 m:0.4 m", "1000 kg", "--stroke: '-0.4 m:0.4 m' moves the centre of mass to y = -4.56"),
])
def test_design_checks_the_stroke_against_the_platform_before_work(stroke, mass, words, tmp_path):
    out = tmp_path / "d.toml"
    res = runner.invoke(app, ["design", "cho2022-xstage", "--stroke", stroke, "--moving-mass", mass, "--quiet",
                              "--out", str(out)])
    assert words in _line(res)
    assert not out.exists()


@pytest.mark.parametrize("args, words", [
    (["--seeds", "0:100000", "--static", "1s"], "--seeds: the simulation (100,000 runs, 1.2e+05 s at 10000 Hz) has"),
    (["--seeds", "0:1000000000000", "--static", "1s"], "'0:1000000000000' is 1,000,000,000,000 runs; a batch"),
    (["--velocities", "1mm/s,2mm/s", "--seeds", "0:60000"], "--velocities: 2 velocities x 60,000 seeds is 120,000"),
    (["--velocities", "0.01mm/s"], "--velocities: the simulation (7e+04 s at 10000 Hz) has 700,000,000 samples"),
])
def test_simulate_batches_are_sized_before_work(args, words, monkeypatch):
    monkeypatch.setattr("stagelab.memory.available_memory", lambda: 8 * 10 ** 9)
    line = _line(runner.invoke(app, ["dualstage", "simulate", *args, "--no-progress"]))
    assert words in line


@pytest.mark.parametrize("args, words", [
    (["--cycles", "10000000000"], "--cycles: the repeatability test (15 points x 10,000,000,000 cycles) has"),
    (["--points", "100000000"], "--points: the repeatability test (100,000,000 points x 25 cycles) has 2,500,000,000"),
])
def test_a_repeatability_track_is_sized_before_work(args, words, tmp_path, monkeypatch):
    monkeypatch.setattr("stagelab.memory.available_memory", lambda: 8 * 10 ** 9)
    monkeypatch.setattr("stagelab.lmstage.repeatability.simulate_batch", _never_called)
    out = tmp_path / "r.json"
    line = _line(runner.invoke(app, ["repeatability", "cho2022-no4", *args, "--json", str(out)]))
    assert words in line and "more than the 8 GB available" in line and not out.exists()


def test_the_library_sizes_a_repeatability_track_before_drawing_its_random_effects(monkeypatch):
    monkeypatch.setattr("stagelab.memory.available_memory", lambda: 8 * 10 ** 9)
    monkeypatch.setattr("stagelab.lmstage.repeatability.simulate_batch", _never_called)
    stage = lmstage.stagefile.load("cho2022-no4")
    with pytest.raises(StageConfigError) as exc:
        lmstage.repeatability.run_repeatability(stage, lmstage.repeatability.RepeatabilitySpec(cycles=10 ** 10))
    assert exc.value.key == "repeatability.cycles"


def _never_called(*_, **__):
    raise AssertionError("the track was simulated although it cannot be held")


@pytest.mark.parametrize("args, name", [
    (["yaw", "-1"], "STAGE"), (["dualstage", "modes", "-2.5"], "STAGE"), (["reproduce", "-1"], "PAPER"),
    (["yaw", "-.5"], "STAGE"),
])
def test_a_positional_value_starting_with_a_dash_names_its_argument(args, name):
    line = _line(runner.invoke(app, args))
    word = args[-1]
    assert line.startswith(f"error: {name}: '{word}' starts with '-' and was read as an option")
    assert f"-- {word})" in line


def test_an_unknown_short_option_is_still_an_unknown_option():
    assert "-x: no such option" in _line(runner.invoke(app, ["yaw", "-x"]))


def _env():
    src = str(Path(__file__).resolve().parent.parent / "src")
    return dict(os.environ, PYTHONPATH=src + os.pathsep + os.environ.get("PYTHONPATH", ""), MPLBACKEND="Agg")


@pytest.mark.parametrize("args", [["yaw", "--help"], ["stage", "show", "pechgraber2025"], ["stage", "list"]])
def test_output_into_a_closed_pipe_exits_quietly(args):
    read, write = os.pipe()
    os.close(read)
    try:
        proc = subprocess.run([sys.executable, "-c", "from stagelab.cli import main; main()", *args], stdout=write,
                              stderr=subprocess.PIPE, text=True, env=_env(), timeout=120)
    finally:
        os.close(write)
    assert proc.returncode == 141 and proc.stderr == "", proc.stderr


@pytest.mark.parametrize("sig, code, word", [(signal.SIGTERM, 143, "terminated (SIGTERM)"),
                                             (signal.SIGINT, 130, "interrupted")])
def test_a_stopped_sweep_keeps_its_finished_chunks_and_says_how_to_go_on(sig, code, word, tmp_path):
    proc = subprocess.Popen(
        # 40,000 designs in chunks of 2: still running when its first chunk is seen, even if this process is kept
        # off the CPU for seconds (a signal that reaches a process already exiting is not acted on)
        [sys.executable, "-c", "from stagelab.cli import main; main()", "sweep", "cho2022-no4", "--grid",
         "fo=0:0.9:40000", "--out", "s.nc", "--no-progress", "--chunk-size", "2", "--numerics", "cho2022"],
        cwd=tmp_path, env=_env(), stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    parts = tmp_path / "s.nc.parts"
    deadline = time.time() + 900  # a first run compiles the kernels before its first chunk (minutes on a loaded machine)
    while not list(parts.glob("chunk_*")) and time.time() < deadline and proc.poll() is None:
        time.sleep(0.05)
    assert proc.poll() is None, "the sweep ended before it could be stopped"
    proc.send_signal(sig)
    _out, err = proc.communicate(timeout=120)
    lines = [ln for ln in err.splitlines() if ln.strip() and not ln.startswith("stagelab: compiling")]
    assert proc.returncode == code and len(lines) == 1, err
    assert lines[0].startswith(f"error: {word}; the finished chunks are kept in 's.nc.parts'"), err
    assert "--resume" in lines[0] and not (tmp_path / "s.nc").exists()
    assert not [p for p in tmp_path.rglob("*") if p.name.startswith(".") and ".tmp" in p.name]


@pytest.mark.parametrize("args, words", [
    (["yaw", "cho2022-no4", "--fo", "0.5", "--fo=0.8"], "--fo: given 2 times ('0.5', '0.8'); give it once"),
    (["sweep", "cho2022-no4", "--grid", "fo=0.5,0.8", "--out", "a.nc", "--out", "b.nc"], "--out: given 2 times"),
    (["dualstage", "simulate", "--static", "1s", "--no-progress", "--no-progress"],
     "--progress: given 2 times ('--no-progress', '--no-progress'); give --progress or --no-progress once"),
    (["sweep", "cho2022-no4", "--grid", "fo=0.5,0.8", "--out", "a.nc", "--progress", "--no-progress"],
     "--progress: given 2 times ('--progress', '--no-progress'); give --progress or --no-progress once"),
    (["sweep", "cho2022-no4", "--grid", "fo=0.5,0.8", "--out", "a.nc", "--quiet", "-q"],
     "--quiet: given 2 times ('--quiet', '-q'); give it once"),
    (["yaw", "cho2022-no4", "--set", "friction.mu=0.1", "--set", "friction.mu = 0.2"],
     "--set: friction.mu is set twice ('friction.mu=0.1', 'friction.mu = 0.2'); set it once"),
])
def test_an_option_of_one_value_given_twice_is_refused(args, words, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert words in _line(runner.invoke(app, args))
    assert not list(tmp_path.iterdir())


def test_a_repeatable_option_and_a_value_after_the_double_dash_are_not_counted_twice():
    res = runner.invoke(app, ["yaw", "--point", "cm", "--point", "centre", "--fo", "5", "--", "cho2022-no4"])
    assert "--fo: expected a force offset FO" in _line(res)


#: --set on the dual-stage file -> the start of its error
DUAL_REFUSALS = {
    "controller.yaw.kp=1e300": "controller.yaw.kp: expected a gain of magnitude at most 1e13 1/s**2",
    "controller.coarse.kp=1e300": "controller.coarse.kp: expected a gain of magnitude at most 1e9 rev/(s*m)",
    "name=1": "name: expected a string, got 1", "description=nan": "description: expected a string, got nan",
}


@pytest.mark.parametrize("override", sorted(DUAL_REFUSALS))
def test_dual_stage_gains_and_texts_of_the_stage_file_are_checked(override):
    words = DUAL_REFUSALS[override]
    with pytest.raises(StageConfigError) as info:
        doc = load_stage("pechgraber2025", (override,))
        dualstage.load(doc)
        read_controller(doc)
    assert words in str(info.value)


@pytest.mark.parametrize("args, name", [(["yaw"], "f.toml"), (["dualstage", "identify", "--free", "m_p"], "f.csv")])
def test_a_fifo_given_as_an_input_file_is_refused_instead_of_waiting(args, name, tmp_path):
    fifo = tmp_path / name
    os.mkfifo(fifo)
    line = _line(runner.invoke(app, [*args, str(fifo)]))
    assert "is not a regular file (a FIFO, device or socket); expected a" in line


@pytest.mark.parametrize("args, words", [
    (["yaw", "loop.toml"], "stage: stage file 'loop.toml' is a symbolic link in a loop"),
    (["yaw", "dangling.toml"], "stage: stage file 'dangling.toml' is a symbolic link to 'nowhere.toml', which does not"),
    (["dualstage", "loop", "pechgraber2025", "--controller", "loop.toml"],
     "--controller: controller file 'loop.toml' is a symbolic link in a loop"),
])
def test_a_broken_symbolic_link_given_as_a_file_says_what_it_is(args, words, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    os.symlink("loop.toml", "loop.toml")
    os.symlink("nowhere.toml", "dangling.toml")
    assert words in _line(runner.invoke(app, args))


def _disk_full(monkeypatch, name: str, after: int = 0) -> None:
    """The sweep's writes of files named ``name*`` fail half-way with ENOSPC once ``after`` of them succeeded."""
    done = []

    def full(path, write, suffix=".tmp"):
        def half(tmp):
            write(tmp)
            with open(tmp, "r+b") as fh:
                fh.truncate(os.path.getsize(tmp) // 2)
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

        if Path(path).name.startswith(name) and len(done) >= after:
            return fileio.atomic_write(path, half, suffix)
        done.append(path) if Path(path).name.startswith(name) else None
        return fileio.atomic_write(path, write, suffix)

    monkeypatch.setattr(store, "atomic_write", full)
    monkeypatch.setattr(store, "atomic_write_bytes", lambda path, data: full(path, lambda tmp: Path(tmp).write_bytes(data)))


SWEEP = ["sweep", "cho2022-no4", "--grid", "fo=0.1:0.8:0.1", "--out", "s.nc", "--no-progress", "--chunk-size", "2",
         "--numerics", "cho2022"]


@pytest.mark.parametrize("name, after, failed, done", [("chunk_", 2, "s.nc.parts/chunk_000002.npz", 2),
                                                      ("s.nc", 0, "s.nc", 4)])
def test_a_sweep_that_fills_the_disk_keeps_its_finished_chunks_and_resumes(name, after, failed, done, tmp_path,
                                                                            monkeypatch):
    monkeypatch.chdir(tmp_path)
    with monkeypatch.context() as m:
        _disk_full(m, name, after)
        line = _line(runner.invoke(app, SWEEP))
    assert line == (f"error: cannot write {failed!r}: No space left on device; nothing was written; {done} of 4 chunks "
                    "are finished and kept in 's.nc.parts': make room, then the same command with --resume goes on "
                    "from them")
    parts = tmp_path / "s.nc.parts"
    assert sorted(p.name for p in parts.glob("chunk_*")) == [f"chunk_{i:06d}.npz" for i in range(done)]
    assert not (tmp_path / "s.nc").exists() and not [p for p in tmp_path.rglob(".*") if ".tmp" in p.name]
    resumed = runner.invoke(app, [*SWEEP, "--resume"])
    assert resumed.exit_code == 0, resumed.output
    assert f"({4 - done} computed, {done} reused)" in resumed.output
    assert (tmp_path / "s.nc").is_file() and not parts.exists()
