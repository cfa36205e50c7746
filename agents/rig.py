"""A commissioned rig's model: the file ``python -m agents.commission`` writes.

``rig.json`` holds what commissioning identified on one device, so that every later run on it
starts from *its* parameters rather than the nominal ones:

- ``sigma`` (6,): the model to design from, σ = [σ1 A s², σ2 A s², σ3 A s²/m, σ4 A s, σ5 A s,
  σ6 A] at the extension ``extension`` [m] (the upright estimate where one was made, else the
  hanging identification; frictions clipped at 0, as the gain's design does);
- ``sigma_hanging`` (6,) and ``sigma_upright`` (6,) or null: the estimates of each stage;
- ``fixed``: the indices of σ that the self-tuning agent holds at these identified values
  (σ1 and σ6 by default, as the paper's section 7, but from *this* rig);
- ``gain`` (4,): the LQR gain F designed from ``sigma`` (u = −F x);
- ``fit``: residuals and per-parameter spreads of the identification windows;
- ``device``: the device's HELLO identity and limits; ``created`` (ISO 8601, UTC);
  ``durations`` [s] of each stage; ``base``: the ``PlantParams`` fields whose masses, torque
  constant and geometry map σ onto physical parameters (``params_from_sigma``).

``load_rig(path)`` validates every field (a specific ``RigFileError`` naming the field) and
``Rig.params()`` turns the file into the ``PlantParams`` every agent takes as its nominal
model (``agents.registry.make_agent(name, rig_file=...)``, ``agents.deploy --params``).
"""

from __future__ import annotations

import json
import math
import os
from dataclasses import asdict, dataclass, field, fields
from typing import Any

import numpy as np
from numpy.typing import NDArray

from rip_env.errors import InvalidOptionError, InvalidParameterError
from rip_env.params import PlantParams, params_from_sigma, sigma

RIG_FORMAT = "rip-env rig"
RIG_VERSION = 1


class RigFileError(InvalidOptionError):
    """A rig file is missing, not JSON, or has a missing, unknown or invalid field."""


def _vector(name: str, value: Any, n: int) -> tuple[float, ...]:
    if not isinstance(value, (list, tuple)) or len(value) != n:
        raise RigFileError(f"rig file: {name}: expected a list of {n} numbers, found {value!r}")
    out = []
    for v in value:
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
            raise RigFileError(f"rig file: {name}: expected {n} finite numbers, found {value!r}")
        out.append(float(v))
    return tuple(out)


def check_sigma(name: str, s: tuple[float, ...], l1: float) -> None:
    """Raise ``RigFileError`` unless σ can be designed on: σ1..σ3 > 0, frictions ≥ 0 and a
    positive-definite inertia matrix (det = σ1σ2 − σ3²l1²/4 > 0)."""
    if not (s[0] > 0 and s[1] > 0 and s[2] > 0):
        raise RigFileError(f"rig file: {name}: expected σ1, σ2, σ3 > 0, found {list(s[:3])}")
    if min(s[3:]) < 0:
        raise RigFileError(f"rig file: {name}: expected frictions σ4, σ5, σ6 >= 0, found {list(s[3:])}")
    det = s[0] * s[1] - s[2] ** 2 * l1**2 / 4.0
    if not det > 0:
        raise RigFileError(f"rig file: {name}: expected det = σ1σ2 − σ3²l1²/4 > 0, found {det:.4g}")


@dataclass(frozen=True)
class Rig:
    """One commissioned rig (module docstring). Arrays as tuples, SI units."""

    sigma: tuple[float, ...]
    extension: float = 0.0
    sigma_hanging: tuple[float, ...] | None = None
    sigma_upright: tuple[float, ...] | None = None
    fixed: tuple[int, ...] = (0, 5)
    gain: tuple[float, ...] | None = None
    fit: dict[str, Any] = field(default_factory=dict)
    device: dict[str, Any] = field(default_factory=dict)
    durations: dict[str, float] = field(default_factory=dict)
    created: str = ""
    base: dict[str, float] = field(default_factory=dict)

    def base_params(self) -> PlantParams:
        """The ``PlantParams`` the file names as its base (default fields where absent)."""
        try:
            return PlantParams().replace(**self.base)
        except (InvalidParameterError, TypeError) as e:
            raise RigFileError(f"rig file: base: {e}") from None

    def params(self) -> PlantParams:
        """Physical parameters whose σ at ``extension`` equals ``sigma``: ``params_from_sigma``
        on the base's masses and kτ (the base link's mass raised, and where that is not enough
        the extension's mass lowered, where the identified σ2, σ3 need it); σ's dependence on d
        is then the base's extension's, which one identified length cannot give."""
        base = self.base_params()
        s0 = np.asarray(self.sigma) - (sigma(base, self.extension) - sigma(base, 0.0))
        try:
            return params_from_sigma(s0, base=base)
        except InvalidParameterError as e:
            first = e
        # σ2(d) and σ3(d) depend on the base link only through J2 and r = mb·ab, so its mass is
        # free: a heavier base link with its CoM closer to the pivot carries the same r with less
        # inertia, which makes a measured (σ2, σ3) pair reachable that the nominal mass is not.
        # Where even that fails (σ3 below what the nominal extension alone gives), the
        # extension's d-dependence, which σ̂ at one length cannot give anyway, is the part to
        # give up: its mass is scaled down until the base link's share of r is positive again.
        for b in (base, _lighter_extension(base, s0)):
            kt, me, ae, ie = b.torque_constant, b.extension_mass, b.extension_com, b.extension_inertia
            r_base = s0[2] * kt - me * ae
            room = s0[1] * kt - ie - me * ae**2
            if r_base > 0 and room > 0:
                try:
                    return params_from_sigma(s0, base=b.replace(base_mass=max(b.base_mass, 1.05 * r_base**2 / room)))
                except InvalidParameterError:
                    pass
        raise RigFileError(f"rig file: sigma: {first}") from None

    def sigma_array(self) -> NDArray[np.float64]:
        """``sigma`` as a float64 array (6,)."""
        return np.asarray(self.sigma, dtype=np.float64)

    def to_json(self) -> dict[str, Any]:
        """The file's JSON object."""
        d = asdict(self)
        return {"format": RIG_FORMAT, "version": RIG_VERSION, **d}

    def save(self, path: str | os.PathLike[str]) -> None:
        """Write the file (atomically: a temporary file renamed over ``path``)."""
        tmp = f"{os.fspath(path)}.tmp"
        with open(tmp, "w", encoding="utf-8") as f:
            json.dump(self.to_json(), f, indent=2)
            f.write("\n")
        os.replace(tmp, path)


def _lighter_extension(base: PlantParams, s0: NDArray[np.float64]) -> PlantParams:
    """``base`` with the extension's mass and inertia scaled so that it carries half of the
    measured r = σ3·kτ and at most half of J2 = σ2·kτ (unchanged where it already does)."""
    kt, me, ae = base.torque_constant, base.extension_mass, base.extension_com
    j_ext = base.extension_inertia + me * ae**2
    f = min(1.0, 0.5 * s0[2] * kt / (me * ae), 0.5 * s0[1] * kt / j_ext)
    if not f > 0:
        return base
    return base.replace(extension_mass=me * f, extension_inertia=base.extension_inertia * f)


_FIELDS = {f.name for f in fields(Rig)}


def rig_from_json(obj: Any) -> Rig:
    """Validate a decoded rig file (``RigFileError`` naming the first bad field)."""
    if not isinstance(obj, dict):
        raise RigFileError(f"rig file: expected a JSON object, found {type(obj).__name__}")
    if obj.get("format") != RIG_FORMAT:
        raise RigFileError(f"rig file: format: expected {RIG_FORMAT!r}, found {obj.get('format')!r}")
    if obj.get("version") != RIG_VERSION:
        raise RigFileError(f"rig file: version: expected {RIG_VERSION}, found {obj.get('version')!r}")
    body = {k: v for k, v in obj.items() if k not in ("format", "version")}
    unknown = sorted(set(body) - _FIELDS)
    if unknown:
        raise RigFileError(f"rig file: unknown field(s) {unknown}; expected some of {sorted(_FIELDS)}")
    if "sigma" not in body:
        raise RigFileError("rig file: sigma: missing (expected a list of 6 numbers)")
    kw: dict[str, Any] = {}
    base = body.get("base", {})
    if not isinstance(base, dict):
        raise RigFileError(f"rig file: base: expected an object of PlantParams fields, found {base!r}")
    kw["base"] = dict(base)
    try:
        l1 = PlantParams().replace(**base).arm_length
    except (InvalidParameterError, TypeError) as e:
        raise RigFileError(f"rig file: base: {e}") from None
    for name in ("sigma", "sigma_hanging", "sigma_upright"):
        if body.get(name) is not None:
            kw[name] = _vector(name, body[name], 6)
            check_sigma(name, kw[name], l1)
    if body.get("gain") is not None:
        kw["gain"] = _vector("gain", body["gain"], 4)
    ext = body.get("extension", 0.0)
    if isinstance(ext, bool) or not isinstance(ext, (int, float)) or not math.isfinite(ext) or ext < 0:
        raise RigFileError(f"rig file: extension: expected a finite length >= 0 [m], found {ext!r}")
    kw["extension"] = float(ext)
    fixed = body.get("fixed", [0, 5])
    if (
        not isinstance(fixed, (list, tuple))
        or any(isinstance(i, bool) or not isinstance(i, int) or not 0 <= i <= 5 for i in fixed)
        or len(set(fixed)) != len(fixed) or len(fixed) >= 6
    ):
        raise RigFileError(f"rig file: fixed: expected distinct indices in [0, 5], not all six, found {fixed!r}")
    kw["fixed"] = tuple(int(i) for i in fixed)
    for name in ("fit", "device", "durations"):
        v = body.get(name, {})
        if not isinstance(v, dict):
            raise RigFileError(f"rig file: {name}: expected an object, found {v!r}")
        kw[name] = v
    created = body.get("created", "")
    if not isinstance(created, str):
        raise RigFileError(f"rig file: created: expected an ISO 8601 string, found {created!r}")
    kw["created"] = created
    rig = Rig(**kw)
    rig.params()  # σ must map onto physical parameters
    return rig


def load_rig(path: str | os.PathLike[str]) -> Rig:
    """Read and validate ``path`` (``RigFileError`` for a missing file, bad JSON or a bad field)."""
    try:
        with open(path, encoding="utf-8") as f:
            text = f.read()
    except OSError as e:
        raise RigFileError(f"rig file {os.fspath(path)!r}: cannot be read: {e.strerror}") from None
    try:
        obj = json.loads(text)
    except json.JSONDecodeError as e:
        raise RigFileError(f"rig file {os.fspath(path)!r}: not JSON: {e}") from None
    return rig_from_json(obj)
