"""SSP carries the model-exchange interface: ssd:Component implementation="ModelExchange"."""
import zipfile

import numpy as np
from helpers.c_fmus import c_fmu
from lxml import etree

from cosim.engine.master import simulate
from cosim.io.ssp import read_ssp, write_ssp
from cosim.io.ssp.common import NSMAP, SSD_FILE
from cosim.io.system_file import system_from_dict


def _ball_system(interface):
    return system_from_dict({
        "experiment": {"step": 0.01, "stop_time": 1.5, "algorithm": "jacobi", "solver": "rk4"},
        "components": {"ball": {"fmu": str(c_fmu("bouncing_ball", 2)), "interface": interface,
                                "parameters": {"e": 0.5}}},
    }, "ball.toml")


def test_an_fmi2_me_component_goes_out_and_comes_back_as_model_exchange(tmp_path):
    system = _ball_system("me")
    path = write_ssp(system, {}, tmp_path / "ball.ssp")
    with zipfile.ZipFile(path) as archive:
        ssd = etree.fromstring(archive.read(SSD_FILE))
    component = ssd.find("ssd:System/ssd:Elements/ssd:Component", NSMAP)
    assert component.get("implementation") == "ModelExchange"
    read = read_ssp(path, tmp_path / "x")
    assert read.system["components"]["ball"]["interface"] == "me"
    again = system_from_dict(read.system, str(path))
    ours, theirs = simulate(system), simulate(again)
    assert ours.completed and theirs.completed
    np.testing.assert_array_equal(ours.values, theirs.values)  # the same integration, bit for bit
    assert ours.events == theirs.events == {"ball": {"time": 0, "state": ours.events["ball"]["state"],
                                                     "step": 0, "input": 0}}
    assert ours.events["ball"]["state"] > 5
