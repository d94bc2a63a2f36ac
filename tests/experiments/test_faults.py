"""`telerehab experiment faults`: settings, the configs it writes, a real run of two faults."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from telerehab.config.master import load_master_config
from telerehab.config.slave import load_slave_config
from telerehab.errors import ConfigError
from telerehab.experiments.faults import FAULTS, FaultsConfig, injection, parse_faults
from telerehab.experiments.faults.live import LiveSession

ROW_KEYS = {
    "fault",
    "time_to_hold_ms",
    "hold_needed",
    "peak_force_n",
    "peak_speed_m_s",
    "recovered",
    "episodes_lost",
    "passed",
}


def test_only_names_faults_and_a_wrong_name_lists_them() -> None:
    assert parse_faults(None) == FAULTS
    assert parse_faults("clock_jump, master_crash") == ("master_crash", "clock_jump")
    with pytest.raises(ConfigError, match="available: master_crash, slave_crash"):
        parse_faults("master_crash,power_cut")
    with pytest.raises(ConfigError, match="trial_s"):
        FaultsConfig(trial_s=3.0)
    with pytest.raises(ConfigError, match="unknown or repeated"):
        FaultsConfig(faults=("clock_jump", "clock_jump"))


def test_flapping_windows_are_200_ms_down_300_ms_up() -> None:
    windows = FaultsConfig().outages_s()
    assert windows == ((3.0, 3.2), (3.5, 3.7), (4.0, 4.2), (4.5, 4.7), (5.0, 5.2))


@pytest.mark.parametrize("fault", ["link_flapping", "burst_loss", "delay_steps", "clock_jump"])
def test_each_scheduled_fault_writes_configs_both_sides_load(tmp_path: Path, fault: str) -> None:
    cfg = FaultsConfig()
    inj = injection(fault, cfg)  # type: ignore[arg-type]
    session = LiveSession(
        tmp_path, fault, cfg, impairment=inj.impairment,  # type: ignore[arg-type]
        slave_clock=inj.slave_clock,
    )
    slave = load_slave_config(session.slave_toml)
    master = load_master_config(session.master_toml)
    assert slave.link.session_id == master.link.session_id
    assert slave.link.network.listen == master.link.network.connect
    for side in (slave, master):
        imp = side.link.impairment
        if fault == "link_flapping":
            assert imp.outages_s == cfg.outages_s()
        elif fault == "burst_loss":
            assert imp.loss == "gilbert_elliott" and imp.ge_loss_in_bad == 1.0
        elif fault == "delay_steps":
            assert imp.delay_steps_s == cfg.delay_steps_s
        else:
            assert not imp.scheduled
    assert slave.clock.wall_clock_steps_s == (cfg.clock_jumps_s if fault == "clock_jump" else ())
    assert master.clock.wall_clock_steps_s == ()


def test_the_router_topology_makes_both_sides_clients(tmp_path: Path) -> None:
    session = LiveSession(tmp_path, "router_restart", FaultsConfig(), router=True)
    slave = load_slave_config(session.slave_toml)
    master = load_master_config(session.master_toml)
    assert slave.link.network.mode == master.link.network.mode == "client"
    assert slave.link.network.listen == ()
    assert slave.link.network.connect == master.link.network.connect == (session.endpoint,)


def test_a_wrong_fault_name_on_the_command_line_exits_2_with_the_choices(tmp_path: Path) -> None:
    run = subprocess.run(
        [sys.executable, "-m", "telerehab.cli", "experiment", "faults", "--out",
         str(tmp_path / "x"), "--only", "earthquake"],
        capture_output=True, text=True, timeout=60, check=False,
    )
    assert run.returncode == 2
    assert "unknown fault 'earthquake'" in run.stderr and "clock_jump" in run.stderr
    assert not (tmp_path / "x").exists()


@pytest.mark.integration
@pytest.mark.slow
def test_two_faults_against_live_processes_pass_and_say_why(tmp_path: Path) -> None:
    out = tmp_path / "faults"
    run = subprocess.run(
        [sys.executable, "-m", "telerehab.cli", "experiment", "faults", "--seed", "0",
         "--out", str(out), "--only", "link_flapping,clock_jump", "--quiet"],
        capture_output=True, text=True, timeout=240, check=False,
    )
    assert run.returncode == 0, run.stdout + run.stderr
    report = json.loads((out / "report.json").read_text())
    assert report["all_passed"] is True
    rows = {r["fault"]: r for r in report["rows"]}
    assert list(rows) == ["link_flapping", "clock_jump"]
    for row in rows.values():
        assert ROW_KEYS <= set(row)
        assert row["passed"] is True and row["failures"] == []
        assert row["recovered"] is True
        assert row["episodes_lost"] == 0 and row["dataset_problems"] == []
        assert row["episodes_verified_against_signals"] == 1
        assert row["unexplained_holds"] == 0
        assert row["recording_flag_seen"] is True  # the feedback said it was recording
        assert row["session_peak_force_n"] < 60.0 and row["session_peak_speed_m_s"] < 0.3
        assert (out / "figures" / f"{row['fault']}.png").stat().st_size > 10_000
        # Every gap beyond the watchdog (the fault's, or a loop stalled by a loaded host)
        # held the slave within the timeout and two ticks.
        for event in row["events"]:
            if event["hold_needed"]:
                assert 50.0 <= event["time_to_hold_ms"] <= 52.0
    flap = rows["link_flapping"]
    assert flap["hold_needed"] is True
    assert 50.0 <= flap["time_to_hold_ms"] <= flap["hold_deadline_ms"] == 52.0
    # 5 cuts of 200 ms: 1000 messages withheld each way, counted in the senders' own ticks.
    assert 995 <= flap["sent_lost"]["commands"] <= 1010  # 200 or 201 ticks per window
    assert 995 <= flap["sent_lost"]["feedback"] <= 1010
    # Each cut held the slave (on a loaded host a loop catching up runs its ticks faster than
    # real time, so a cut may reach the other side shorter, or merged with a stall).
    assert flap["holds_in_window"] >= 3
    assert flap["master_link_down_ms"] is not None and flap["master_link_down_ms"] <= 52.0
    jump = rows["clock_jump"]
    assert jump["hold_needed"] is False
    # The slave's clock did jump (+5 s, then back) and its receiver saw it, without a hold.
    assert [round(s) for s in jump["wall_clock_steps_seen_s"]] == [5, -5]
    assert jump["slave_link"]["late"] > 2000
    assert jump["sent_lost"] == {"commands": 0, "feedback": 0}
    markdown = (out / "report.md").read_text()
    assert "| link_flapping | yes |" in markdown and "| clock_jump | no |" in markdown
