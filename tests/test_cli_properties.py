"""Property tests over generated stage documents and command lines.

Every outcome is a result or a :class:`StagelabError` (on the command line:
the run is reached, or exit code 2 with one ``error:`` line), never another
exception, and a failing command leaves an existing output file as it was.
The commands' computations are replaced by a stub that ends the run with exit
code 99 once every input has been validated, so that an example costs no
simulation.
"""

import copy
import functools
import tomllib

import pytest
import typer
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from typer.testing import CliRunner

from stagelab.cli import app
from stagelab.config import stage_text
from stagelab.config.toml_writer import dumps
from stagelab.errors import StagelabError

REACHED = 99  # exit code of the stub that stands in for a command's computation
UNITS = ["", " kg", " m", " mm", " um", " N/m", " N*s/mm", " s", " m/s^2", " %", " Hz", " rad", " blorbs", " kg*m**2"]

numbers = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True, width=32),
    st.integers(min_value=-10**6, max_value=10**6),
    st.sampled_from([0.0, -1.0, 1e-300, 1e300]),
)
quantity_text = st.builds(lambda x, u: f"{x}{u}", numbers, st.sampled_from(UNITS))
values = st.one_of(
    numbers, quantity_text, st.booleans(), st.text(max_size=8),
    st.lists(st.one_of(numbers, quantity_text), max_size=3),
    st.fixed_dictionaries({"value": quantity_text}, optional={"source": st.sampled_from(["paper", "guess"])}),
    st.just({}),
)


def _leaves(node, path=()):
    """Paths of every value of a parsed TOML document (tables and arrays of tables walked into)."""
    if isinstance(node, dict):
        for k, v in node.items():
            yield (*path, k)
            yield from _leaves(v, (*path, k))
    elif isinstance(node, list):
        for i, v in enumerate(node):
            if isinstance(v, dict):
                yield from _leaves(v, (*path, i))


def _mutated(doc: dict, draw) -> dict:
    doc = copy.deepcopy(doc)
    for _ in range(draw(st.integers(1, 3))):
        paths = list(_leaves(doc))
        if not paths:
            break
        path = draw(st.sampled_from(paths))
        parent = doc
        for part in path[:-1]:
            parent = parent[part]
        action = draw(st.sampled_from(["replace", "replace", "delete", "sibling"]))
        if action == "replace":
            parent[path[-1]] = draw(values)
        elif action == "delete":
            del parent[path[-1]]
        elif isinstance(parent, dict):
            parent[draw(st.sampled_from(["colour", "mass", "k9", "value", "x"]))] = draw(values)
    return doc


@st.composite
def stage_documents(draw, name):
    return _mutated(tomllib.loads(stage_text(name)), draw)


def _load_outcome(path, kind):
    from stagelab.dualstage import load as load_dualstage
    from stagelab.lmstage import load as load_lmstage

    try:
        (load_lmstage if kind == "lmstage" else load_dualstage)(str(path))
    except StagelabError:
        pass  # a one-line error naming the key: fine; anything else propagates and fails the test


def _toml(doc: dict) -> str | None:
    try:
        return dumps(doc)
    except StagelabError:  # the writer refuses what TOML cannot hold (a NaN key, ...)
        return None


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(data=st.data(), name=st.sampled_from(["cho2022-no4", "pechgraber2025"]))
def test_generated_stage_documents_load_or_fail_with_a_stagelab_error(tmp_path, data, name):
    text = _toml(data.draw(stage_documents(name)))
    if text is None:
        return
    path = tmp_path / "stage.toml"
    path.write_text(text, encoding="utf-8")
    _load_outcome(path, "lmstage" if name.startswith("cho") else "dualstage")


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(data=st.data(), name=st.sampled_from(["cho2022-no4", "pechgraber2025"]))
def test_damaged_stage_text_loads_or_fails_with_a_stagelab_error(tmp_path, data, name):
    raw = stage_text(name).encode("utf-8")
    start = data.draw(st.integers(0, len(raw)))
    stop = data.draw(st.integers(start, min(len(raw), start + 40)))
    insert = data.draw(st.binary(max_size=6) | st.sampled_from([b"", b"[", b"=", b'"', b"\n[[rails]]\n", b"\xff"]))
    path = tmp_path / "stage.toml"
    path.write_bytes(raw[:start] + insert + raw[stop:])
    _load_outcome(path, "lmstage" if name.startswith("cho") else "dualstage")


# ---------------------------------------------------------------------------
# command lines
# ---------------------------------------------------------------------------
def _stub(*_args, **_kwargs):
    raise typer.Exit(code=REACHED)


@pytest.fixture
def stubbed(monkeypatch):
    """The computations of yaw, sweep, tune and simulate replaced by :func:`_stub`."""
    import stagelab.cli.dualstage_control as control
    import stagelab.cli.dualstage_simulate as simulate
    import stagelab.cli.lmstage as yaw
    import stagelab.cli.lmstage_studies as studies

    monkeypatch.setattr(yaw, "simulate", _stub)
    monkeypatch.setattr(studies, "run_study", _stub)
    monkeypatch.setattr(control, "tune_control", _stub)
    monkeypatch.setattr(simulate, "simulate", _stub)


texts = st.one_of(quantity_text, st.text(max_size=6), st.sampled_from(["nan", "inf", "-1", "", "0", "1e400"]))
floats_typed = st.one_of(numbers.map(str), st.sampled_from(["abc", "", "1e", "nan"]))
set_keys = st.sampled_from(["platform.mass", "platform.length", "rails[0].damping", "drive.fo", "profile.t_acc",
                            "nosuch.key", "platform", "flexure.k1", "platform.m_p", "geometry.B", "kind"])
overrides = st.lists(st.builds(lambda k, v: f"{k}={v}", set_keys, texts), max_size=2)
outputs = st.sampled_from(["keep.json", "keep.png", "out.xyz", "sub/out.json", ".", "keep.json/x.json"])


def _option(flag, strategy):
    return st.one_of(st.just([]), strategy.map(lambda v: [flag, v]))


def _command_lines():
    yaw = st.tuples(st.just(["yaw"]), st.sampled_from(["cho2022-no4", "pechgraber2025", "nosuch", "stage.toml"]),
                    *(_option(f, floats_typed) for f in ("--fo", "--cm", "--cs", "--mu")),
                    *(_option(f, texts) for f in ("--pa", "--damping")),
                    _option("--formulation", st.sampled_from(["newton-euler", "cho2022", "x"])),
                    _option("--point", st.sampled_from(["cm", "centre", "nosuch"])),
                    overrides.map(lambda s: [a for o in s for a in ("--set", o)]),
                    _option("--json", outputs), _option("--plot", outputs))
    tune = st.tuples(st.just(["dualstage", "tune"]), st.sampled_from(["pechgraber2025", "cho2022-no4"]),
                     *(_option(f, floats_typed) for f in ("--fc", "--pm", "--fs", "--integral-ratio")),
                     _option("--on", st.sampled_from(["unit-mass", "stiction", "x"])),
                     overrides.map(lambda s: [a for o in s for a in ("--set", o)]), _option("--json", outputs))
    simulate = st.tuples(st.just(["dualstage", "simulate"]), st.just("pechgraber2025"),
                         _option("--velocity", texts), _option("--static", texts),
                         _option("--mode", st.sampled_from(["dual", "spindle", "x"])),
                         _option("--out", st.sampled_from(["keep.nc", "x.csv", "."])), _option("--json", outputs))
    sweep = st.tuples(st.just(["sweep"]), st.just("cho2022-no4"),
                      st.lists(st.builds(lambda k, v: f"{k}={v}", st.sampled_from(["fo", "cm", "pa", "nosuch", ""]),
                                         st.one_of(texts, st.sampled_from(["0:1:0.5", "0,1", "1:0:0.1", "0:1:0"]))),
                               max_size=2).map(lambda g: [a for s in g for a in ("--grid", s)]),
                      _option("--out", st.sampled_from(["keep.nc", "x.csv", "s.nc"])),
                      _option("--random", st.sampled_from(["0", "-3", "5", "abc"])), _option("--json", outputs))
    return st.one_of(yaw, tune, simulate, sweep).map(lambda parts: [a for p in parts for a in (p if isinstance(p, list) else [p])])


KEPT = {"keep.json": b'{"kept": true}\n', "keep.png": b"\x89PNG kept", "keep.nc": b"kept"}


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(args=_command_lines())
def test_command_lines_reach_the_run_or_fail_with_one_error_line(stubbed, tmp_path, args):
    for name, data in KEPT.items():
        (tmp_path / name).write_bytes(data)
    (tmp_path / "stage.toml").write_text(stage_text("cho2022-no4"), encoding="utf-8")
    args = [str(tmp_path / a) if a in (*KEPT, "stage.toml", "out.xyz", "sub/out.json", ".", "keep.json/x.json",
                                       "x.csv", "s.nc") else a for a in args]
    result = CliRunner().invoke(app, args)
    assert result.exit_code in (2, REACHED), (args, result.exit_code, result.output)
    assert "Traceback" not in result.output
    if result.exit_code == 2:
        lines = [ln for ln in result.output.splitlines() if ln.strip()]
        assert len(lines) == 1 and lines[0].startswith("error: "), (args, result.output)
        for name, data in KEPT.items():
            assert (tmp_path / name).read_bytes() == data, (args, name)


def test_the_stub_is_reached_by_a_valid_command_line(stubbed):
    assert CliRunner().invoke(app, ["yaw", "cho2022-no4", "--pa", "10 um"]).exit_code == REACHED


@functools.lru_cache(maxsize=1)
def _number_params():
    """(parameter, the Click context of its command) of an unbounded float option and an unbounded int option."""
    import sys

    from stagelab.cli.lazy import load_command

    yaw = load_command("yaw", "stagelab.cli.lmstage")
    repeatability = load_command("repeatability", "stagelab.cli.lmstage_studies")
    context = sys.modules[typer.BadParameter.__module__.rsplit(".", 1)[0] + ".core"].Context
    fo = next(p for p in yaw.params if p.name == "fo")
    cycles = next(p for p in repeatability.params if p.name == "cycles")
    return {float: (fo, context(yaw)), int: (cycles, context(repeatability))}


@settings(max_examples=120, deadline=None)
@given(kind=st.sampled_from([float, int]), text=st.one_of(
    st.from_regex(r"[+-]?[0-9]{1,20}(\.[0-9]{1,20})?([eE][+-]?[0-9]{1,4})?", fullmatch=True),
    st.floats(allow_nan=True, allow_infinity=True).map(repr), st.integers().map(str),
    st.text(alphabet="0123456789+-.eE_ xinfa", max_size=12)))
def test_a_typed_number_is_read_as_typers_own_coercion_reads_it(kind, text):
    from stagelab.cli.group import _coercion, _PlainValues

    param, ctx = _number_params()[kind]
    plain = _PlainValues(param.type_descriptor)
    assert plain._typed_number("12", kind) == kind(12)
    quick = plain._typed_number(text, kind)
    if quick is None:
        return  # not plainly spelt: typer's own coercion reads it, as it would without stagelab
    own = _coercion.build_runtime_param(param.type_descriptor).coerce(text, param=param, ctx=ctx)
    assert type(quick) is type(own) is kind and quick == own, (text, quick, own)
