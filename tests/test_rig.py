"""Rig files (agents.rig): round trip, the physical parameters they stand for, and errors that
name the bad field."""

from __future__ import annotations

import json

import numpy as np
import pytest

from agents.rig import RIG_FORMAT, RIG_VERSION, Rig, RigFileError, load_rig, rig_from_json
from rip_env.params import PlantParams, sigma


def _good(**changes):
    s = sigma(PlantParams(), 0.0)
    obj = {"format": RIG_FORMAT, "version": RIG_VERSION, "sigma": (s * 1.1).tolist(), "extension": 0.0,
           "gain": [-1.0, -1.5, 35.0, 6.0], "fixed": [0, 5]}
    obj.update(changes)
    return obj


@pytest.mark.parametrize(
    "d, scale",
    [
        (0.3, [1.2, 1.05, 1.1, 2.0, 1.0, 0.5]),
        # σ2 down while σ3 goes up: out of reach of the nominal base-link mass
        (0.0, [1.2, 0.9, 1.1, 2.0, 1.0, 0.5]),
        # σ3 below what the nominal extension alone gives (a strong motor, a light pendulum)
        (0.0, [0.75, 0.4, 0.7, 4.0, 1.4, 1.5]),
    ],
)
def test_round_trip_and_params(tmp_path, d, scale):
    s = sigma(PlantParams(), d) * np.array(scale)
    rig = Rig(sigma=tuple(s), extension=d, sigma_hanging=tuple(s), gain=(-1.0, -1.5, 35.0, 6.0))
    path = tmp_path / "rig.json"
    rig.save(path)
    back = load_rig(path)
    assert back == rig
    # the parameters stand for the identified σ at the extension it was identified at
    np.testing.assert_allclose(sigma(back.params(), d), s, rtol=1e-12)


@pytest.mark.parametrize(
    "change, match",
    [
        ({"format": "other"}, "format"),
        ({"version": 2}, "version"),
        ({"sigma": [1.0, 2.0]}, "sigma"),
        ({"sigma": [1.0, 2.0, 3.0, 4.0, 5.0, float("nan")]}, "sigma"),
        ({"sigma": [-1.0, 0.03, 0.03, 0.0, 0.0, 0.0]}, "sigma"),
        ({"sigma": [0.01, 0.01, 1.0, 0.0, 0.0, 0.0]}, "det"),
        ({"sigma_hanging": "x"}, "sigma_hanging"),
        ({"gain": [1, 2, 3]}, "gain"),
        ({"extension": -1}, "extension"),
        ({"fixed": [0, 7]}, "fixed"),
        ({"fixed": [0, 1, 2, 3, 4, 5]}, "fixed"),
        ({"base": {"no_such_field": 1.0}}, "no_such_field"),
        ({"base": {"torque_constant": -1.0}}, "torque_constant"),
        ({"colour": "red"}, "colour"),
        ({"fit": []}, "fit"),
    ],
)
def test_bad_fields_are_named(change, match):
    with pytest.raises(RigFileError, match=match):
        rig_from_json(_good(**change))


def test_missing_sigma_and_bad_files(tmp_path):
    obj = _good()
    del obj["sigma"]
    with pytest.raises(RigFileError, match="sigma: missing"):
        rig_from_json(obj)
    with pytest.raises(RigFileError, match="cannot be read"):
        load_rig(tmp_path / "absent.json")
    p = tmp_path / "bad.json"
    p.write_text("{not json")
    with pytest.raises(RigFileError, match="not JSON"):
        load_rig(p)
    p.write_text(json.dumps([1, 2]))
    with pytest.raises(RigFileError, match="JSON object"):
        load_rig(p)
