"""The recorded columns, frozen: one home per side must not change a name or the order.

A demonstration's or imitation's file holds these columns in this order; a change here is a
format change of every recorded dataset.
"""

from telerehab.experiments.demonstrations import RMKT_COLUMNS, TMKT_COLUMNS
from telerehab.experiments.imitation import IMITATION_COLUMNS
from telerehab.robot.columns import SLAVE_COLUMNS
from telerehab.robot.recording import RECORD_COLUMNS
from telerehab.teleoperator.side import MASTER_COLUMNS

_SLAVE = (
    "tick",
    "time_s",
    "wall_time_s",
    "s_m",
    "sd_m_s",
    "s_ref_m",
    "sd_ref_m_s",
    "force_n",
    "drawer_m",
    "error_m",
    "off_axis_m",
    "cmd_position_m",
    "cmd_velocity_m_s",
    "cmd_age_s",
    "hold",
    "limits_active",
    "force_limit_active",
    "speed_limit_active",
    "accepted",
    "energy_in_j",
    "energy_out_j",
    "pc_dissipated_j",
)

_RMKT = (
    "tick",
    "time_s",
    "wall_time_s",
    "s_m",
    "sd_m_s",
    "s_ref_m",
    "sd_ref_m_s",
    "force_n",
    "drawer_m",
    "error_m",
    "off_axis_m",
    "limits_active",
    "hand_force_n",
    "reference_m",
    "reference_m_s",
    "patient_force_n",
)

_TMKT = (
    "tick",
    "time_s",
    "wall_time_s",
    "s_m",
    "sd_m_s",
    "s_ref_m",
    "sd_ref_m_s",
    "force_n",
    "drawer_m",
    "error_m",
    "off_axis_m",
    "cmd_position_m",
    "cmd_velocity_m_s",
    "cmd_age_s",
    "hold",
    "limits_active",
    "force_limit_active",
    "speed_limit_active",
    "accepted",
    "energy_in_j",
    "energy_out_j",
    "pc_dissipated_j",
    "hand_force_n",
    "reference_m",
    "reference_m_s",
    "patient_force_n",
    "master_time_s",
    "master_wall_time_s",
    "master_handle_m",
    "master_handle_m_s",
    "master_cmd_position_m",
    "master_cmd_velocity_m_s",
    "master_rendered_force_n",
    "master_feedback_force_n",
    "master_seen_drawer_m",
    "master_slave_position_m",
    "master_feedback_age_s",
    "master_link_up",
    "master_accepted",
    "master_energy_in_j",
    "master_energy_out_j",
    "master_pc_dissipated_j",
    "master_pc_damping_n_s_m",
)

_IMITATION = (
    "tick",
    "time_s",
    "wall_time_s",
    "s_m",
    "sd_m_s",
    "s_ref_m",
    "sd_ref_m_s",
    "cmd_velocity_m_s",
    "gmr_velocity_m_s",
    "gmr_variance_m2_s2",
    "gmr_log_marginal",
    "force_n",
    "drawer_m",
    "end_stop_force_n",
    "patient_force_n",
    "limits_active",
)

_MASTER = (
    "tick",
    "time_s",
    "wall_time_s",
    "handle_m",
    "handle_m_s",
    "cmd_position_m",
    "cmd_velocity_m_s",
    "hand_force_n",
    "rendered_force_n",
    "feedback_force_n",
    "seen_drawer_m",
    "slave_position_m",
    "feedback_age_s",
    "link_up",
    "accepted",
    "energy_in_j",
    "energy_out_j",
    "pc_dissipated_j",
    "pc_damping_n_s_m",
)

_RECORD = (
    "tick",
    "time_s",
    "wall_time_s",
    "s_m",
    "sd_m_s",
    "s_ref_m",
    "sd_ref_m_s",
    "force_n",
    "drawer_m",
    "error_m",
    "off_axis_m",
    "cmd_position_m",
    "cmd_velocity_m_s",
    "cmd_age_s",
    "hold",
    "limits_active",
    "force_limit_active",
    "speed_limit_active",
    "accepted",
    "energy_in_j",
    "energy_out_j",
    "pc_dissipated_j",
    "patient_force_n",
)


def test_columns_are_the_recorded_ones() -> None:
    assert SLAVE_COLUMNS == _SLAVE
    assert RMKT_COLUMNS == _RMKT
    assert TMKT_COLUMNS == _TMKT
    assert IMITATION_COLUMNS == _IMITATION
    assert MASTER_COLUMNS == _MASTER
    assert RECORD_COLUMNS == _RECORD
