"""A platform that does not follow its profile: detected, said with the numbers, never reported as converged."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from stagelab.cli import app
from stagelab.errors import SimulationError
from stagelab.lmstage import Numerics, load, pack, simulate
from stagelab.lmstage.design import DesignSpace, optimise
from stagelab.lmstage.motion import LAG_FRACTION, STUCK_FRACTION, Motion, require_drive, rest_friction
from stagelab.lmstage.studies import evaluate_stages, run_study

USER = Path(__file__).resolve().parent.parent / "data" / "user-1x2m-430kg.toml"
FAST = Numerics(check_convergence=False)


def test_motion_fraction_severity_and_message():
    stuck = Motion(travelled=7.18e-6, commanded=0.049, friction=1190.0, drive=955.5, t=0.1)
    assert stuck.stuck and not stuck.lags and stuck.fraction == pytest.approx(7.18e-6 / 0.049)
    assert stuck.message() == ("the platform does not follow its profile: it travels 7.18 um of the commanded 49 mm by "
                               "t = 0.1 s (0.0147 %); friction at rest 1.19 kN exceeds the drive force m a = 956 N")
    lagging = Motion(travelled=0.03, commanded=0.049, friction=191.0, drive=955.5, t=0.1)
    assert lagging.lags and not lagging.stuck and "lags its profile" in lagging.message()
    assert "friction at rest 191 N below the drive force" in lagging.message()
    batch = Motion(np.array([0.0, 0.03, 0.049]), np.full(3, 0.049), np.zeros(3), np.ones(3), 0.1)
    assert batch.stuck.tolist() == [True, False, False] and batch.lags.tolist() == [False, True, False]
    assert batch.row(1).lags and STUCK_FRACTION < LAG_FRACTION
    with pytest.raises(SimulationError, match=r"does not follow its profile: .*; lower mu or the parallelism error"):
        stuck.check()
    lagging.check()
    assert lagging.yaw_label == "yaw (t = end of acceleration; the platform lags its profile)"
    assert batch.row(2).yaw_label == "converged yaw (t = end of acceleration)"


def test_rest_friction_counts_the_weight_and_the_preload_of_the_rail_offset():
    no4 = load("cho2022-no4", ["friction.mu=0.2"])
    assert rest_friction(pack(no4))[0] == pytest.approx(0.2 * 97.5 * 9.8, rel=1e-12)
    preloaded = rest_friction(pack(no4.with_study(pa=20e-6)))[0]
    assert preloaded > 97.5 * 9.8  # above m a: the rail offset pushes the blocks


def test_user_stage_with_high_friction_is_refused_before_any_work():
    st = load(USER, ["friction.mu=0.3"])
    with pytest.raises(SimulationError, match=r"friction at rest 2.32 kN exceeds the open-loop drive force m a = 884 N"):
        require_drive(pack(st), st.name)
    space = DesignSpace(budget=20.0, region_y=(0.5, 0.9))
    with pytest.raises(SimulationError, match="user-1x2m as given cannot follow its profile"):
        optimise(st, space)
    require_drive(pack(load(USER)))  # the stage as written moves


def test_simulate_flags_a_platform_standing_still_and_sweeps_mark_its_cell():
    st = load("cho2022-no4", ["friction.mu=0.2"]).with_study(pa=20e-6)
    res = simulate(st, numerics=FAST)
    assert res.motion.stuck and not res.follows_profile
    assert res.motion.travelled < 1e-4 and res.motion.commanded == pytest.approx(0.049, rel=1e-9)
    assert "does not follow its profile" in repr(res)
    moving = simulate(load("cho2022-no4"), numerics=FAST)
    assert moving.follows_profile and not moving.motion.lags and "profile" not in repr(moving)
    frac = evaluate_stages([st, load("cho2022-no4")], numerics=FAST, refine=False)["travel_fraction"]
    assert frac[0] < STUCK_FRACTION and frac[1] == pytest.approx(moving.motion.fraction, rel=1e-6)
    ds = run_study("cho2022-no4", ["mu=0.02,0.2"], fixed={"pa": 20e-6}, metrics=["yaw_urad"], progress=False,
                   refine=False).to_dataset()
    assert ds.travel_fraction.sel(mu=0.2) < STUCK_FRACTION < ds.travel_fraction.sel(mu=0.02)


def _one_line(res, code=2):
    assert res.exit_code == code, res.output
    lines = [ln for ln in res.output.splitlines() if ln.strip()]
    assert len(lines) == 1 and lines[0].startswith("error: ") and "Traceback" not in res.output, res.output
    return lines[0]


def test_cli_yaw_refuses_a_platform_that_never_moves():
    res = CliRunner().invoke(app, ["yaw", "cho2022-no4", "--mu", "0.2", "--pa", "20um"])
    line = _one_line(res)
    assert "does not follow its profile: it travels 7.18 um of the commanded 49 mm" in line
    assert "friction at rest 1.19 kN exceeds the drive force m a = 956 N" in line and "converged" not in res.output


def test_cli_sweep_marks_cells_design_and_repeatability_refuse(tmp_path):
    runner = CliRunner()
    res = runner.invoke(app, ["sweep", str(USER), "--grid", "mu=0.01,0.3", "--out", str(tmp_path / "s.nc"),
                              "--no-progress", "--no-refine"])
    assert res.exit_code == 0, res.output
    assert "warning: in 1 of 2 cells the platform does not follow its profile" in res.output.replace("\n", " ")
    out = tmp_path / "d.toml"
    line = _one_line(runner.invoke(app, ["design", str(USER), "--set", "friction.mu=0.3", "--out", str(out)]))
    assert "cannot follow its profile: friction at rest 2.32 kN exceeds the open-loop drive force" in line
    assert not out.exists()
    line = _one_line(runner.invoke(app, ["repeatability", str(USER), "--set", "friction.mu=0.3", "--cycles", "2",
                                         "--points", "3"]))
    assert "cannot follow its profile" in line
