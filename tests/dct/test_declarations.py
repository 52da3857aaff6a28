"""The component declarations (dct.declaration): the reference table of the docs is generated from
them, and a network whose rows do not fit them is refused when its model is built."""
from pathlib import Path

import numpy as np
import pytest

from drivetrain.dct import components as C
from drivetrain.dct.declaration import markdown
from drivetrain.dct.network import N_ICOLS, N_PCOLS, Network

DOCS = Path(__file__).resolve().parents[2] / "docs" / "components.md"


def test_docs_table_is_generated_from_the_declarations():
    """docs/components.md is what the declarations print (regenerate: python -m drivetrain.dct.components)."""
    assert DOCS.read_text() == markdown(C.COMPONENTS)


def test_the_column_constants_are_the_declared_columns():
    """The constants the kernels index with name the declared columns in order: the last column of
    each table is its width minus one (a column added to a declaration but not to the constants, or
    the reverse, fails at import or here)."""
    assert (C.SP_A, C.SI_ACC) == (N_PCOLS["spring"] - 1, N_ICOLS["spring"] - 1)
    assert (C.SY_HDOG, C.YI_G) == (N_PCOLS["sync"] - 1, N_ICOLS["sync"] - 1)
    assert (C.CL_WLOCK, C.CI_G) == (N_PCOLS["clutch"] - 1, N_ICOLS["clutch"] - 1)
    assert (C.PM_PY, C.MI_PE) == (N_PCOLS["pmg"] - 1, N_ICOLS["pmg"] - 1)
    assert (C.DR_NV, C.DI_RE) == (N_PCOLS["drive"] - 1, N_ICOLS["drive"] - 1)
    with pytest.raises(AssertionError, match="not the declared"):
        C.SPRING.p_cols("ra", "rb", "c", "k", "clearance", "ramp", "stiffening")


def _two_bodies() -> Network:
    net = Network()
    a, b = net.body("a", 1.0), net.body("b", 2.0)
    net.set_inputs(np.array([0.0, 1.0]), np.zeros((1, 2)), ("u",))
    net.add("spring", [1.0, 1.0, 10.0, 0.1, 0.0, 1e-3, 0.0],
            [a, b, a, net.out("F"), net.out("pe"), net.acc("damper_loss")])
    return net


@pytest.mark.parametrize("row, match", [
    (([1.0, 1.0, 10.0], [0, 1, 0, 0, 1, 0]), "expected 7 parameters"),
    (([1.0] * 7, [0, 5, 0, 0, 1, 0]), "index 'b' \\(body\\) is 5, outside 0..1"),
    (([1.0] * 7, [0, 1, 0, 0, 9, 0]), "index 'energy' \\(rec\\) is 9"),
    (([1.0, 1.0, -10.0, 0.1, 0.0, 1e-3, 0.0], [0, 1, 0, 0, 1, 0]), "parameter 'k' is -10, outside its range >= 0"),
    (([1.0, 1.0, 10.0, np.nan, 0.0, 1e-3, 0.0], [0, 1, 0, 0, 1, 0]), "parameter 'c' is nan"),
])
def test_a_row_that_does_not_fit_its_declaration_is_refused(row, match):
    net = _two_bodies()
    assert len(net.model()) > 0                               # the well-formed network builds
    p, ix = row
    ix = list(ix)
    ix[5] = net.acc("damper_loss")
    net.add("spring", p, ix)
    with pytest.raises(ValueError, match=match):
        net.model()
    with pytest.raises(ValueError, match="unknown component type"):
        net.add("gearbox", [], [])
