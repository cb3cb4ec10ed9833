"""The NetPC's answer to a command is the PSoC's verdict: it holds a command to the PSoC's own
``[psoc.limits]``, as the frame it becomes decodes (the DBC's resolution), so ``ok: true``
is never said of a command the firmware then refuses."""

from __future__ import annotations

import pytest

from axebot import ConfigError, Simulation, load_scenario

# wheel_kp's upper limit off the DBC's 0.0001 grid: 0.23956 is below it but is sent as 0.2396
EDGE = 0.23957


def gains(wheel_kp: float) -> dict[str, float]:
    return {"kp": 3.0, "ki": 0.002, "wheel_kp": wheel_kp, "wheel_ki": 0.051}


COMMANDS = [("gains", gains(0.2)), ("gains", gains(0.2395)), ("gains", gains(0.23956)),   # within, on the grid below
            ("gains", gains(0.24)), ("gains", gains(2.0)),       # above; far above, within what the frame carries
            ("goal", [2.7, 0.0, 0.0]), ("goal", [2.75, 0.0, 0.0]),   # either side of goal_x_m = [-2.7, 2.7]
            ("trajectory", {"radius_m": 3.0, "omega_radps": 0.1})]


def answers_and_refusals(run_dir, netpc_checks: bool) -> tuple[list, list[bool]]:
    """Each command's answer, and whether the PSoC refused it."""
    scenario = load_scenario("idle", run={"duration_s": 5.0}, psoc={"limits": {"wheel_kp": [0.0, EDGE]}})
    answers, refused = [], []
    with Simulation(scenario, run_dir) as sim:
        if not netpc_checks:
            sim.participants["netpc"].limits = None            # the DBC's ranges only, as before
        firmware = sim.participants["psoc"].firmware
        for n, (kind, value) in enumerate(COMMANDS):
            sim.run(until_s=0.2 * (n + 1))
            before = sum(firmware.state.rejected_commands.values())
            getattr(sim, kind)(*value) if kind == "goal" else getattr(sim, kind)(**value)
            sim.run(until_s=0.2 * (n + 1) + 0.15)        # three T_C: the kinematic task has polled it
            answers.append(sim.replies[-1])
            refused.append(sum(firmware.state.rejected_commands.values()) > before)
            if kind == "gains" and answers[-1]["ok"] and not refused[-1]:
                assert [w.kp for w in firmware.wheel_pi] == [pytest.approx(value["wheel_kp"], abs=1e-4)] * 3
    return answers, refused


def test_each_answer_is_what_the_psoc_then_does(tmp_path):
    answers, refused = answers_and_refusals(tmp_path / "checked", netpc_checks=True)
    ok = [a["ok"] for a in answers]
    assert ok == [True, True, False, False, False, True, False, False] and not any(refused)
    assert "SetGains.wheel_kp = 0.2396 outside [0, 0.23957] (psoc.limits.wheel_kp)" in answers[2]["error"]
    assert "psoc.limits.goal_x_m" in answers[6]["error"] and "psoc.limits.trajectory_radius_m" in answers[7]["error"]
    # what was refused is what the PSoC refuses when it is sent: the NetPC's check off
    unchecked, psoc_refused = answers_and_refusals(tmp_path / "unchecked", netpc_checks=False)
    assert all(a["ok"] for a in unchecked) and psoc_refused == [not k for k in ok]


def test_a_mission_step_the_psoc_would_refuse_is_refused_before_the_run():
    with pytest.raises(ConfigError, match=r"mission: the PSoC would refuse this gains: .*psoc\.limits\.wheel_kp"):
        load_scenario("idle", mission=[{"at_s": 0.1, "gains": gains(1.5)}])
    with pytest.raises(ConfigError, match=r"mission: the PSoC would refuse this goal: .*psoc\.limits\.goal_x_m"):
        load_scenario("idle", mission=[{"at_s": 0.1, "goal": [2.9, 0.0, 0.0]}])     # within the DBC's


def test_a_fleet_goal_beyond_a_robots_limits_in_its_own_frame_is_one_line_and_leaves_nothing_open(tmp_path):
    from harness.live_run import axebot as axebot_cli

    # point's goal (2, 3) seen from robot 1 of four, which starts at x = -0.75: x = 2.75 > 2.7
    out = axebot_cli("up", "--scenario", "point", "--robots", "4", "--inline", "--duration", "1",
                     "--run-dir", str(tmp_path / "run"))
    assert out.returncode != 0
    assert out.stderr.strip().splitlines() == [
        "axebot up: mission: the PSoC would refuse this goal: GoalPose.x = 2.75 outside [-2.7, 2.7] "
        "(psoc.limits.goal_x_m) (a goal is sent in the odometry frame of a robot that starts at [-0.75, 0.0, 0.0])"]
    assert not (tmp_path / "run").exists()
