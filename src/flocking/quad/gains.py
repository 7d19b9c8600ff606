"""Gains and limits of the control cascade, named after the autopilot parameters they mirror.

Field names are PX4's parameter names in lower case, with PX4's units (SI, except angles in
degrees where PX4 uses degrees). :data:`PX4_DEFAULTS` holds PX4's defaults (v1.14 parameter
reference); :func:`arducopter_gains` maps ArduCopter's PSC_* / ATC_* defaults onto the same
cascade. Torque-like rate-loop outputs are normalised as in PX4: ``u = 1`` is the torque unit of
:func:`flocking.quad.mixer.torque_unit`.
"""

from __future__ import annotations

from dataclasses import dataclass, replace


@dataclass(frozen=True)
class CascadeGains:
    """Gains and limits of position -> velocity -> thrust -> attitude -> rate loops.

    Position / velocity (PX4 ``mc_pos_control``):

    - ``mpc_xy_p``, ``mpc_z_p`` [1/s]: velocity setpoint per position error.
    - ``mpc_xy_vel_p_acc``, ``mpc_z_vel_p_acc`` [1/s], ``..._i_acc`` [1/s^2], ``..._d_acc`` [-]:
      acceleration per velocity error, its integral, and per measured acceleration.
    - ``mpc_xy_vel_max``, ``mpc_z_vel_max_up``, ``mpc_z_vel_max_dn`` [m/s]: speed limits.
    - ``mpc_tiltmax_air`` [deg]: tilt limit of the thrust vector.
    - ``mpc_thr_min``, ``mpc_thr_max``, ``mpc_thr_xy_marg`` [-]: collective-thrust limits and
      the horizontal margin kept when the vertical axis saturates, as fractions of the maximum
      total thrust.
    - ``mpc_veld_lp`` [Hz]: low-pass cut-off of the measured acceleration (the D term).

    Attitude (PX4 ``mc_att_control``): ``mc_roll_p``, ``mc_pitch_p``, ``mc_yaw_p`` [1/s] rate
    per attitude error; ``mc_yaw_weight`` [-] (yaw's share of the attitude error, reduced-
    attitude control); ``mc_rollrate_max``, ``mc_pitchrate_max``, ``mc_yawrate_max`` [deg/s].

    Rates (PX4 ``mc_rate_control``): ``mc_*rate_p`` [1/(rad/s)], ``_i`` [1/rad], ``_d``
    [1/(rad/s^2)], ``_ff`` [1/(rad/s)] in normalised torque; integrator limits ``mc_rr_int_lim``,
    ``mc_pr_int_lim``, ``mc_yr_int_lim`` [-]; ``imu_dgyro_cutoff`` [Hz] low-pass of the rate
    derivative.
    """

    mpc_xy_p: float = 0.95
    mpc_xy_vel_p_acc: float = 1.8
    mpc_xy_vel_i_acc: float = 0.4
    mpc_xy_vel_d_acc: float = 0.2
    mpc_z_p: float = 1.0
    mpc_z_vel_p_acc: float = 4.0
    mpc_z_vel_i_acc: float = 2.0
    mpc_z_vel_d_acc: float = 0.0
    mpc_xy_vel_max: float = 12.0
    mpc_z_vel_max_up: float = 3.0
    mpc_z_vel_max_dn: float = 1.5
    mpc_tiltmax_air: float = 45.0
    mpc_thr_min: float = 0.12
    mpc_thr_max: float = 1.0
    mpc_thr_xy_marg: float = 0.3
    mpc_veld_lp: float = 5.0
    mc_roll_p: float = 6.5
    mc_pitch_p: float = 6.5
    mc_yaw_p: float = 2.8
    mc_yaw_weight: float = 0.4
    mc_rollrate_max: float = 220.0
    mc_pitchrate_max: float = 220.0
    mc_yawrate_max: float = 200.0
    mc_rollrate_p: float = 0.15
    mc_rollrate_i: float = 0.2
    mc_rollrate_d: float = 0.003
    mc_rollrate_ff: float = 0.0
    mc_pitchrate_p: float = 0.15
    mc_pitchrate_i: float = 0.2
    mc_pitchrate_d: float = 0.003
    mc_pitchrate_ff: float = 0.0
    mc_yawrate_p: float = 0.2
    mc_yawrate_i: float = 0.1
    mc_yawrate_d: float = 0.0
    mc_yawrate_ff: float = 0.0
    mc_rr_int_lim: float = 0.3
    mc_pr_int_lim: float = 0.3
    mc_yr_int_lim: float = 0.3
    imu_dgyro_cutoff: float = 30.0

    def with_(self, **changes) -> CascadeGains:
        """A copy with some gains changed."""
        return replace(self, **changes)

    def scaled_rates(self, factor: float) -> CascadeGains:
        """A copy with the rate-loop P, I, D, FF gains multiplied by ``factor``."""
        names = [
            f"mc_{axis}rate_{term}"
            for axis in ("roll", "pitch", "yaw")
            for term in ("p", "i", "d", "ff")
        ]
        return replace(self, **{k: getattr(self, k) * factor for k in names})


PX4_DEFAULTS = CascadeGains()


def arducopter_gains() -> CascadeGains:
    """ArduCopter 4.x defaults mapped onto the cascade.

    PSC_POSXY_P 1.0, PSC_VELXY_P/I/D 2.0/1.0/0.5, PSC_POSZ_P 1.0, PSC_VELZ_P 5.0; ATC_ANG_RLL_P,
    ATC_ANG_PIT_P, ATC_ANG_YAW_P 4.5; ATC_RAT_RLL_P/I/D and ATC_RAT_PIT_P/I/D 0.135/0.135/0.0036,
    ATC_RAT_YAW_P/I 0.18/0.018, rate IMAX 0.5; ANGLE_MAX 30 deg; WPNAV_SPEED 10 m/s,
    WPNAV_SPEED_UP 2.5 m/s, WPNAV_SPEED_DN 1.5 m/s. ArduCopter keeps its vertical integrator
    in the acceleration loop (PSC_ACCZ_*), which this cascade does not have: the vertical
    velocity loop here has no integrator (the hover thrust is known exactly). ArduCopter's input
    shaping (square-root controllers, acceleration limits) is not modelled; the yaw weight is
    PX4's.
    """
    return CascadeGains(
        mpc_xy_p=1.0,
        mpc_xy_vel_p_acc=2.0,
        mpc_xy_vel_i_acc=1.0,
        mpc_xy_vel_d_acc=0.5,
        mpc_z_p=1.0,
        mpc_z_vel_p_acc=5.0,
        mpc_z_vel_i_acc=0.0,
        mpc_xy_vel_max=10.0,
        mpc_z_vel_max_up=2.5,
        mpc_z_vel_max_dn=1.5,
        mpc_tiltmax_air=30.0,
        mc_roll_p=4.5,
        mc_pitch_p=4.5,
        mc_yaw_p=4.5,
        mc_rollrate_p=0.135,
        mc_rollrate_i=0.135,
        mc_rollrate_d=0.0036,
        mc_pitchrate_p=0.135,
        mc_pitchrate_i=0.135,
        mc_pitchrate_d=0.0036,
        mc_yawrate_p=0.18,
        mc_yawrate_i=0.018,
        mc_yawrate_d=0.0,
        mc_rr_int_lim=0.5,
        mc_pr_int_lim=0.5,
        mc_yr_int_lim=0.5,
    )


__all__ = ["PX4_DEFAULTS", "CascadeGains", "arducopter_gains"]
