"""End to end on the emulator: a rig that differs from the nominal one is commissioned from
hanging (identification, swing-up, catch, one upright window), the rig file is written, and the
self-tuning agent then balances on that file's model (issue 11's acceptance, short version)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from agents.commission import LINK_WARN, commission
from agents.deploy import main as deploy_main
from agents.rig import load_rig
from rip_env.hardware.faults import emulator_process
from rip_env.params import PlantParams, sigma

pytestmark = pytest.mark.slow

# pendulum +30 %, kτ −20 %, arm friction ×1.8
_P = PlantParams()
PLANT = {
    "base_mass": _P.base_mass * 1.3, "extension_mass": _P.extension_mass * 1.3,
    "base_inertia": _P.base_inertia * 1.3, "extension_inertia": _P.extension_inertia * 1.3,
    "torque_constant": _P.torque_constant * 0.8, "arm_viscous": _P.arm_viscous * 1.8,
    "arm_coulomb": _P.arm_coulomb * 1.8,
}


def test_commission_then_deploy_on_a_non_nominal_emulated_rig(tmp_path: Path) -> None:
    plant = tmp_path / "plant.json"
    plant.write_text(json.dumps(PLANT))
    rig_file = tmp_path / "rig.json"
    # Lockstep: on a loaded CI machine the real-time emulator missed 77 % of its samples and
    # the swing-up never caught in 120 s; the physics of commissioning is what is tested here
    # (real-time behaviour has its own tests). A 500 ms watchdog: a loaded machine stalls for
    # more than the 20 ms default outside the lockstep phases too.
    with emulator_process("--tcp", "0", "--test-commands", "--lockstep", "--watchdog-ms", "500", "--seed", "1",
                          "--plant", str(plant)) as emu:
        res = commission(emu.url, seconds=120.0, place="emulator", log_path=None, backend_kwargs={"timeout": 1.0})
        assert res.completed, res.reason
        res.rig.save(rig_file)
        rig = load_rig(rig_file)
        true0 = sigma(PlantParams().replace(**PLANT), 0.0)
        err = np.abs(np.asarray(rig.sigma_hanging) - true0) / true0
        if res.link_quality <= LINK_WARN:
            # the estimate is only as good as the real-time link (the CLI warns otherwise)
            assert np.all(err[:3] < 0.1), err
        assert rig.device["device_id"].startswith("rip-emulator")
        assert set(rig.durations) >= {"identify", "swing_up", "total"}
        report = tmp_path / "deploy.json"
        rc = deploy_main(["--agent", "self-tuning", "--params", str(rig_file), "--port", emu.url,
                          "--place", "emulator", "--seconds", "5", "--timeout", "1", "--log", "none",
                          "--json", str(report)])
        assert rc == 0
        r = json.loads(report.read_text())
        # "truncated": the run's step cap (5 s of device time) came before 5 s of wall time, as
        # it does in lockstep on a fast machine; either way it balanced to the end
        assert r["ended_by"] in ("time", "truncated") and r["max_abs_theta2"] < 0.3


def test_bad_rig_file_is_a_usage_error(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    bad = tmp_path / "rig.json"
    bad.write_text(json.dumps({"format": "rip-env rig", "version": 1, "sigma": [1, 2]}))
    with pytest.raises(SystemExit) as e:
        deploy_main(["--agent", "self-tuning", "--params", str(bad), "--port", "socket://127.0.0.1:9"])
    assert e.value.code == 2
    assert "sigma" in capsys.readouterr().err


@pytest.mark.parametrize("argv", [["--seconds", "-1"], ["--seconds", "nan"], ["--place", "hand"]])
def test_commission_cli_mistakes_are_usage_errors(argv: list[str]) -> None:
    from agents.commission import main

    with pytest.raises(SystemExit) as e:
        main(["--port", "socket://127.0.0.1:9", "--out", "rig.json", *argv])
    assert e.value.code == 2
