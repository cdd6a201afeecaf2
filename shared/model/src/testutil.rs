//! The default chair configuration for unit tests, built in code so tests do
//! not read files (the config crate tests the shipped `config/chair.toml`).

use crate::lti::TfSpec;
use crate::params::*;

pub fn uv1w() -> InclinometerParams {
    InclinometerParams {
        model: "UV-1W".into(),
        g_theta: TfSpec {
            num: vec![13.2],
            den: vec![1.0, 13.2],
        },
        g_accel: TfSpec {
            num: vec![144.0 / 9.81],
            den: vec![1.0, 16.8, 144.0],
        },
        g_accel_assumed: true,
        noise_deg: 0.0,
        bias_deg: 0.0,
        resolution_deg: 0.0,
        range_deg: 45.0,
    }
}

pub fn chair_config() -> ChairConfig {
    ChairConfig {
        rate_hz: 100.0,
        chair: ChairParams {
            mass_kg: 90.0,
            viscous_nspm: 120.0,
            rolling_mu: 0.01,
            wheel_radius_m: 0.3,
            track_width_m: 0.56,
            yaw_inertia_kgm2: 6.0,
            yaw_damping_nms: 10.0,
            gravity_mps2: 9.81,
            brake_torque_nm: 200.0,
            substeps: 10,
        },
        sensors: SensorParams {
            torque: TorqueSensorParams {
                noise_nm: 0.0,
                bias_nm: 0.0,
                resolution_nm: 0.0,
                range_nm: 150.0,
            },
            encoder: EncoderParams {
                counts_per_rev: 4096,
            },
            incl1: uv1w(),
            incl2: uv1w(),
        },
        estimator: EstimatorParams {
            mode: EstimatorMode::Encoder,
            filter_theta: LowPassParams {
                omega_radps: 25.0,
                zeta: 0.707,
            },
            filter_accel: LowPassParams {
                omega_radps: 40.0,
                zeta: 0.707,
            },
            disagree_deg: 1.5,
            disagree_s: 0.3,
            two_sensor_max_condition: 50.0,
            warmup_s: 0.5,
            stuck_s: 0.3,
            max_wheel_speed_mps: 4.0,
            incl_max_rate_dps: 800.0,
            motion: MotionFilterParams { jerk_psd: 50.0 },
            kalman: SlopeKalmanParams {
                jerk_psd: 1000.0,
                slope_psd: 1e-4,
                incl_noise_deg: 1.0,
            },
        },
        control: ControlParams {
            mode: ControlModeParam::Adaptive,
            k_p: 100.0,
            k_d: 20.0,
            lambda: 2.0,
            gamma: [200.0, 600.0, 5.0],
            phi_hat_0: [75.0, 90.0, 0.5],
            phi_min: [30.0, 0.0, 0.0],
            phi_max: [250.0, 400.0, 20.0],
            friction_sign_speed_mps: 0.05,
            proportional_gain: 1.0,
            reference: ReferenceParams {
                mass_kg: 90.0,
                viscous_nspm: 120.0,
                rolling_mu: 0.01,
                yaw_inertia_kgm2: 6.0,
                yaw_damping_nms: 10.0,
            },
            yaw: YawControlParams {
                k_p: 20.0,
                k_d: 8.0,
            },
        },
        safety: SafetyParams {
            motor_torque_max_nm: 40.0,
            speed_max_mps: 1.6667,
            speed_soft_mps: 1.5,
            downhill_speed_soft_mps: 1.3,
            downhill_slope_deg: 2.0,
            governor_gain_per_s: 3.0,
            hands_on_nm: 4.0,
            hands_off_nm: 2.0,
            hold_slope_deg: 1.5,
            still_speed_mps: 0.01,
            hold_after_s: 1.0,
            rollback_speed_mps: 0.03,
            runaway_after_s: 0.3,
            safe_brake_speed_mps: 0.3,
            estimate_max_age_ticks: 3,
            degraded_torque_fraction: 0.5,
        },
        driver: DriverParams {
            watchdog_s: 0.05,
            torque_max_nm: 50.0,
        },
        can: can_params(),
        logging: LoggingParams {
            level: "info".into(),
        },
        viewer: ViewerParams {
            address: "127.0.0.1".into(),
            port: 9876,
            rate_hz: 25.0,
            memory_limit: "64MiB".into(),
        },
        recording: RecordingParams {
            directory: "/var/lib/chair/recordings".into(),
            max_file_mib: 256.0,
            keep_files: 50,
        },
        supervision: SupervisionParams {
            lockstep_budget_ms: 2000.0,
            heartbeat_timeout_s: 3.0,
            io: policy(),
            estimator: policy(),
            controller: policy(),
            logger: policy(),
            viewer: policy(),
        },
        faults: FaultParams { enabled: false },
        ipc: crate::params::IpcParams {
            transport: crate::params::IpcTransport::Iceoryx2,
        },
        realtime: crate::params::RealtimeParams {
            io: Default::default(),
            estimator: Default::default(),
            controller: Default::default(),
            plant: Default::default(),
        },
    }
}

fn policy() -> RestartPolicy {
    RestartPolicy {
        restart: Restart::OnFailure,
        max_restarts: 5,
        window_s: 60.0,
        backoff_ms: 50.0,
    }
}

pub fn can_params() -> can::CanParams {
    let spec = |id, dlc, scale, range| can::FrameSpec {
        id,
        dlc,
        scale,
        range,
        rate_hz: 100.0,
    };
    can::CanParams {
        transport: can::TransportKind::Sim,
        interface: "vcan0".into(),
        sensor_window_fraction: 0.5,
        frames: can::FrameTable {
            sync: spec(0x080, 4, 1.0, f64::MAX),
            torque_left: spec(0x181, 2, 0.01, 150.0),
            torque_right: spec(0x182, 2, 0.01, 150.0),
            encoder_left: spec(0x191, 4, 1.0, f64::MAX),
            encoder_right: spec(0x192, 4, 1.0, f64::MAX),
            incl1: spec(0x1A1, 2, 0.01, 45.0),
            incl2: spec(0x1A2, 2, 0.01, 45.0),
            motor_left: spec(0x201, 4, 0.01, 100.0),
            motor_right: spec(0x202, 4, 0.01, 100.0),
            brake: spec(0x210, 3, 1.0, f64::MAX),
            motor_status: spec(0x281, 4, 1.0, f64::MAX),
        },
    }
}
