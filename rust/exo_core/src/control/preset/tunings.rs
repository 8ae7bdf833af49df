//! The tuned presets, `<preset>_robust` and `<preset>_<rig>`: each the overrides of a preset of
//! [`super::defaults`] that `python -m baselines.tune --robust` (with `--rig`) found.

use super::Table;

/// `p_robust`: overrides of `p` from `python -m baselines.tune --robust`.
const P_ROBUST: &[(&str, f64)] = &[("kp", 0.356)];

/// `pd_robust`: overrides of `pd` from `python -m baselines.tune --robust`.
const PD_ROBUST: &[(&str, f64)] = &[("kp", 0.294), ("kd", 0.00224), ("tau_d", 0.001)];

/// `pid_pid_robust`: overrides of `pid_pid` from `python -m baselines.tune --robust`.
const PID_PID_ROBUST: &[(&str, f64)] = &[
    ("kp", 0.2),
    ("ki", 0.0862),
    ("kd", 0.000729),
    ("inner_kp", 0.5),
    ("inner_ki", 17.3),
];

/// `ffpd_robust`: overrides of `ffpd` from `python -m baselines.tune --robust`.
const FFPD_ROBUST: &[(&str, f64)] = &[
    ("pole1", 55.1),
    ("pole_imag", 139.0),
    ("tau_d", 0.008),
    ("pole2", 71.5),
    ("pole3", 71.5),
];

/// `dob_ffpd_robust`: overrides of `dob_ffpd` from `python -m baselines.tune --robust`.
const DOB_FFPD_ROBUST: &[(&str, f64)] = &[
    ("pole1", 20.5),
    ("pole_imag", 139.0),
    ("tau_d", 0.008),
    ("tau_q", 0.003),
    ("q_order", 2.0),
    ("pole2", 88.8),
    ("pole3", 88.8),
];

/// `ffpd_adaptive_robust`: overrides of `ffpd_adaptive` from `python -m baselines.tune --robust`.
const FFPD_ADAPTIVE_ROBUST: &[(&str, f64)] = &[
    ("pole1", 70.6),
    ("pole_imag", 139.0),
    ("tau_d", 0.008),
    ("pole2", 63.75),
    ("pole3", 63.75),
];

/// `dob_ffpd_adaptive_robust`: overrides of `dob_ffpd_adaptive` from `python -m baselines.tune --robust`.
const DOB_FFPD_ADAPTIVE_ROBUST: &[(&str, f64)] = &[
    ("pole1", 2.21),
    ("pole_imag", 139.0),
    ("tau_d", 0.004),
    ("tau_q", 0.003),
    ("q_order", 2.0),
    ("pole2", 97.945),
    ("pole3", 97.945),
];

/// The `<preset>_stiction` presets: overrides of each preset from
/// `python -m baselines.tune --robust --rig stiction` (started from its `_robust` tuning, on
/// validation episodes with the `stiction` rig's parameters; docs/stiction_rig/baselines.md).
const P_STICTION: &[(&str, f64)] = &[("kp", 0.0431)];
const PD_STICTION: &[(&str, f64)] = &[("kp", 0.0294), ("kd", 0.0089), ("tau_d", 0.001)];
const PID_PID_STICTION: &[(&str, f64)] = &[
    ("kp", 0.0356),
    ("ki", 0.0),
    ("kd", 0.00532),
    ("inner_kp", 0.792),
    ("inner_ki", 0.0),
];
const FFPD_STICTION: &[(&str, f64)] = &[
    ("pole1", 2.21),
    ("pole_imag", 250.0),
    ("tau_d", 0.004),
    ("pole2", 97.945),
    ("pole3", 97.945),
];
const DOB_FFPD_STICTION: &[(&str, f64)] = &[
    ("pole1", 0.5),
    ("pole_imag", 139.0),
    ("tau_d", 0.001),
    ("tau_q", 0.004),
    ("q_order", 2.0),
    ("pole2", 98.8),
    ("pole3", 98.8),
];
const FFPD_ADAPTIVE_STICTION: &[(&str, f64)] = &[
    ("pole1", 4.64),
    ("pole_imag", 250.0),
    ("tau_d", 0.001),
    ("pole2", 96.73),
    ("pole3", 96.73),
];
const DOB_FFPD_ADAPTIVE_STICTION: &[(&str, f64)] = &[
    ("pole1", 7.61),
    ("pole_imag", 186.0),
    ("tau_d", 0.001),
    ("tau_q", 0.003),
    ("q_order", 2.0),
    ("pole2", 95.245),
    ("pole3", 95.245),
];

/// The tuned families, `<preset><suffix>`: each suffix with the overrides of each preset it
/// tunes (a new tuned rig adds one entry here and its tables).
pub(super) const TUNINGS: &[(&str, &[(&str, Table)])] = &[
    (
        "_robust",
        &[
            ("p", P_ROBUST),
            ("pd", PD_ROBUST),
            ("pid_pid", PID_PID_ROBUST),
            ("ffpd", FFPD_ROBUST),
            ("dob_ffpd", DOB_FFPD_ROBUST),
            ("ffpd_adaptive", FFPD_ADAPTIVE_ROBUST),
            ("dob_ffpd_adaptive", DOB_FFPD_ADAPTIVE_ROBUST),
        ],
    ),
    (
        "_stiction",
        &[
            ("p", P_STICTION),
            ("pd", PD_STICTION),
            ("pid_pid", PID_PID_STICTION),
            ("ffpd", FFPD_STICTION),
            ("dob_ffpd", DOB_FFPD_STICTION),
            ("ffpd_adaptive", FFPD_ADAPTIVE_STICTION),
            ("dob_ffpd_adaptive", DOB_FFPD_ADAPTIVE_STICTION),
        ],
    ),
];
