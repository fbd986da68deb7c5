"""--interface me reaches external FMUs too: one with continuous states that offers model
exchange (our C ball, FMI 2.0) runs so; a stateless one (the feedthrough) keeps its table's."""
import json

from helpers.c_fmus import c_fmu

from cosim.cli import main


def test_interface_me_runs_an_external_fmu_with_states_as_model_exchange(tmp_path, capsys):
    scenario = tmp_path / "ball.toml"
    scenario.write_text(f'[experiment]\nstep = 0.01\nstop_time = 1.0\n'
                        f'[components.ball]\nfmu = "{c_fmu("bouncing_ball", 2)}"\n'
                        f'[components.ft]\nfmu = "{c_fmu("feedthrough", 2)}"\n'
                        '[connections]\n"ball.h" = "ft.u_real"\n')
    assert main(["run", str(scenario), "--out", str(tmp_path / "a"), "--quiet"]) == 2  # the ball has no CS
    assert "ball (bouncing_ball-fmi2.fmu) has no CoSimulation interface" in capsys.readouterr().err
    assert main(["run", str(scenario), "--interface", "me", "--out", str(tmp_path / "b"), "--quiet"]) == 0
    meta = json.loads((tmp_path / "b" / "run" / "result.json").read_text())
    assert meta["components"]["ball"]["interface"] == "me" and meta["components"]["ft"]["interface"] == "cs"
    assert meta["events"]["ball"]["state"] == 1  # t1 = sqrt(2 h0 / g) = 0.45 s; the next at 1.08 s
