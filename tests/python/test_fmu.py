"""An FMU plant (the test FMU of tests/fmu/, ctest's BSTUNE_TEST_FMU_DIR) through the Python
module: the command's summary bit for bit, and a bad mapping as ConfigError naming the field."""

import json
import os
import subprocess

import pytest

import bstune

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
CLI = os.environ.get("BSTUNE_CLI", os.path.join(ROOT, "build", "bstune"))
FMU_DIR = os.environ.get("BSTUNE_TEST_FMU_DIR", os.path.join(ROOT, "build", "tests", "fmu"))
FMU = os.path.join(FMU_DIR, "lateral.fmu")

pytestmark = pytest.mark.skipif(not os.path.exists(FMU), reason="the test FMUs are not built")


def scenario(interface):
    with open(os.path.join(ROOT, "tuning", "lane_keeping_model_80kph.json")) as f:
        s = json.load(f)
    sedan = os.path.join(ROOT, "tuning", "vehicles", "c_class_sedan.json")
    s["model"] = {"type": "lateral_error", "vehicle": sedan, "speed_kmh": 80}
    s["plant"] = {"type": "fmu", "path": FMU, "interface": interface,
                  "inputs": {"F_bs": "F_bs", "delta": "delta", "psi_dot_des": "psi_dot_des"},
                  "outputs": {"e1": "e1", "e2": "e2", "e3": "e3", "e4": "e4"},
                  "parameters": {"linear": 0}}
    s["timing"]["plant_substeps"] = 2
    s["timing"]["duration_s"] = 3
    return s


@pytest.mark.parametrize("interface", ["co-simulation", "model-exchange"])
def test_an_fmu_plant_gives_the_commands_summary(tmp_path, interface):
    path = tmp_path / "fmu.json"
    path.write_text(json.dumps(scenario(interface)))
    p = subprocess.run([CLI, "simulate", str(path), "-q", "--no-plots", "--out", str(tmp_path)],
                       capture_output=True, text=True)
    assert p.returncode == 0, p.stderr
    with open(tmp_path / "summary.json") as f:
        summary = json.load(f)
    r = bstune.simulate(scenario(interface))
    assert r.status == "completed"
    assert r.metrics == summary["metrics"]
    assert 0.0 < r.metrics["e1_max_abs"] < 0.1
    if interface == "model-exchange":  # the FMU's own continuous states, as columns
        assert len(r.trace["fmu_x_1_"]) == len(r.trace["t"])


def test_a_bad_fmu_mapping_is_a_config_error_naming_the_field():
    s = scenario("co-simulation")
    s["plant"]["inputs"]["delta"] = "steering"
    with pytest.raises(bstune.ConfigError, match=r"plant\.inputs\.delta.*\"steering\" is not a variable"):
        bstune.simulate(s)


@pytest.mark.parametrize("version", [2, 3])
def test_export_fmu_writes_the_commands_fmu(tmp_path, version):
    import zipfile
    scenario = os.path.join(ROOT, "tuning", "lane_keeping_model_80kph.json")
    p = subprocess.run([CLI, "export-fmu", "--scenario", scenario, "--fmi-version", str(version),
                        "-q", "--out", str(tmp_path / "cli.fmu")], capture_output=True, text=True)
    assert p.returncode == 0, p.stderr
    info = bstune.export_fmu(scenario=scenario, out=tmp_path / "py.fmu", fmi_version=version)
    assert info["controller"] == "backstepping_dob_sta"
    assert info["inputs"] == 12 and info["outputs"] == 14 and info["parameters"] == 28
    with zipfile.ZipFile(tmp_path / "cli.fmu") as a, zipfile.ZipFile(tmp_path / "py.fmu") as b:
        assert sorted(a.namelist()) == sorted(b.namelist())
        for name in a.namelist():  # the same files (the archive's dates aside)
            assert a.read(name) == b.read(name), name
    with pytest.raises(bstune.ConfigError, match="model"):
        bstune.export_fmu(scenario=os.path.join(ROOT, "tuning", "paper_example.json"),
                          out=tmp_path / "p.fmu")
    assert not (tmp_path / "p.fmu").exists()
