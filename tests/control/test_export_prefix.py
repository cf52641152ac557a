"""The C header's symbol prefix must be a C identifier; anything else is refused, not mangled."""

import pytest

from stagelab.control.export import check_c_prefix, write_c_header
from stagelab.errors import StageConfigError


@pytest.mark.parametrize("bad", ["", "1abc", "my-ctrl", "a b", "static", "ctl$", "é"])
def test_c_prefix_that_is_not_an_identifier_is_refused(bad):
    with pytest.raises(StageConfigError) as exc:
        check_c_prefix(bad)
    assert exc.value.key == "prefix"
    assert repr(bad) in str(exc.value)


@pytest.mark.parametrize("good", ["stagelab_ds", "_x", "Ctl2"])
def test_c_prefix_identifier_is_accepted(good):
    assert check_c_prefix(good) == good


def test_header_with_bad_prefix_writes_nothing(tmp_path):
    out = tmp_path / "ctrl.h"
    doc = {"fs_hz": 10000.0, "channels": {}}
    with pytest.raises(StageConfigError):
        write_c_header(out, doc, prefix="9lives")
    assert not out.exists()
