"""A sweep over an FMI 2.0 model-exchange FMU with state events (our C bouncing ball)."""
import pytest
from helpers.c_fmus import c_fmu

from cosim.study.sweep import sweep


def test_a_sweep_runs_the_fmi2_model_exchange_ball_with_each_drop_height(tmp_path):
    scenario = tmp_path / "ball.toml"
    scenario.write_text(f'[experiment]\nstep = 0.01\nstop_time = 1.0\n[components.ball]\n'
                        f'fmu = "{c_fmu("bouncing_ball", 2)}"\ninterface = "me"\n'
                        '[[tracking]]\nsignal = "ball.h"\nreference = "ball.t_impact"\n')
    table = sweep(scenario, grid={"ball.h0": [1.0, 2.0]}, workers=1, out=tmp_path / "out")
    assert list(table["status"]) == ["completed", "completed"]
    # |t_impact - h| is largest at t = 0, where it is h0 (later h <= h0 and t_impact < 1 s)
    assert table["ball.h.max_abs_error"].tolist() == pytest.approx([1.0, 2.0], abs=1e-12)
