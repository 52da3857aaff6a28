"""Shared fixtures: the Table 2.1 system, the 10-DOF chain example, small study configs."""
from __future__ import annotations

import copy
from pathlib import Path

import numpy as np
import pytest

from drivetrain.config import read_toml, validate
from drivetrain.mechanics.lumped import LumpedModel
from drivetrain.uncertainty.study import UncertaintyStudy, build_model

ROOT = Path(__file__).resolve().parents[1]
EXAMPLES = ROOT / "examples"


def table21() -> LumpedModel:
    """Thesis Table 2.1 / Fig. 2.1, as shipped in examples/uncertain_2dof.toml."""
    return build_model(validate(UncertaintyStudy, read_toml(EXAMPLES / "uncertain_2dof.toml")))


@pytest.fixture
def model2() -> LumpedModel:
    return table21()


@pytest.fixture
def chain10() -> LumpedModel:
    return build_model(validate(UncertaintyStudy, read_toml(EXAMPLES / "uncertain_chain10.toml")))


def example_data(name: str) -> dict:
    return copy.deepcopy(read_toml(EXAMPLES / name))


def small_study(name: str = "uncertain_2dof.toml", **uncertainty) -> dict:
    """An example config cut down for fast tests (fewer points and samples)."""
    d = example_data(name)
    d["frequency"]["points"] = 300
    d["frequency"]["zoom_points"] = 60
    d["uncertainty"].update({"samples": 200, **uncertainty})
    return d


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(12345)


def dct_layout(name: str = "dct_sedan.toml"):
    """The network's view (dct.driveline.Layout) of an example DCT's [layout]."""
    from drivetrain.dct.config import DCTStudy
    from drivetrain.dct.model import build_layout

    return build_layout(validate(DCTStudy, read_toml(EXAMPLES / name)).layout)
