//! The simulated chair: eq. (2) for the forward motion with Table I, a yaw
//! degree of freedom driven by the difference of the wheel torques, rolling
//! friction with stiction, a parking brake, the road as built (grades,
//! creases, lips, cross slope, roughness) under its rear wheels and casters,
//! and the inclinometers' continuous dynamics. Integrated with a step finer
//! than the control period; inputs are held over each period.

mod rig;
mod road;
mod roughness;
mod stance;
mod tip;
pub use rig::{Rig, RigKind, RigMotion, RigParams};
pub use road::{MAX_LIP_M, Road, RoadError, RoadParams};
pub use roughness::{RoughnessClass, RoughnessParams};
pub use stance::{Stance, Wheelbase};
pub use tip::{Pitch, TipParams, TipSpec};

pub use onboard::dynamics::{LongitudinalStep, longitudinal_step};
use onboard::dynamics::{caster_load_n, lift_per_nm};
use onboard::lti::{LtiError, ZohSystem};
use onboard::params::{ChairParams, InclinometerParams};

/// Yaw: `I w' = moment - D w`, exact over `h` with the moment held.
fn yaw_step(inertia: f64, damping: f64, moment: f64, w: f64, h: f64) -> (f64, f64) {
    if damping > 0.0 {
        let tau = inertia / damping;
        let w_inf = moment / damping;
        let decay = (-h / tau).exp();
        (
            w_inf + (w - w_inf) * decay,
            w_inf * h + (w - w_inf) * tau * (1.0 - decay),
        )
    } else {
        let a = moment / inertia;
        (w + a * h, w * h + 0.5 * a * h * h)
    }
}

/// Push-rim torques of the person in the chair, [left, right] in N m.
pub trait Human {
    /// Torque at time `t_s` given the chair's forward speed; called once per
    /// integration step, in time order.
    fn torque(&mut self, t_s: f64, speed_mps: f64) -> [f64; 2];
    /// True while the hands are on the rims (for evaluation).
    fn hands_on(&self) -> bool;
    /// The chair's heading and its rate as the person feels them, before
    /// each `torque` (a person who steers uses them; the default ignores them).
    fn see_heading(&mut self, _yaw_rad: f64, _yaw_rate_radps: f64) {}
    /// The torque on both rims together at which the front would come up
    /// now (a person feels the front go light), before each `torque`;
    /// infinite where the frame does not pitch.
    fn feel_front(&mut self, _lift_nm: f64) {}
}

/// The motor driver's input for one period.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct DriveInput {
    pub tau_m_nm: [f64; 2],
    pub brake: bool,
}

/// The chair's true state.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct PlantState {
    pub t_s: f64,
    /// Distance along the path.
    pub x_m: f64,
    pub v_mps: f64,
    /// Mean acceleration over the last integration step.
    pub a_mps2: f64,
    pub yaw_rad: f64,
    pub yaw_rate_radps: f64,
    /// Where the rear axle is above the road (x along its axis).
    pub world_x_m: f64,
    pub world_y_m: f64,
    /// Pitch of the frame with its casters down: the road under its rear
    /// wheels and casters, seen along the heading (`Stance::frame_rad`).
    pub slope_rad: f64,
    /// The grade the rear axle climbs (`Stance::path_rad`), and the road's
    /// tilt across the chair.
    pub path_rad: f64,
    pub roll_rad: f64,
    pub tau_h_nm: [f64; 2],
    /// Motor torque actually applied over the last period.
    pub tau_m_nm: [f64; 2],
    pub brake: bool,
    pub hands_on: bool,
    /// The frame's pitch off the road (front up, issue 17), the casters'
    /// load, and what they would carry without the motors' torque.
    pub pitch_rad: f64,
    pub caster_load_n: f64,
    pub caster_load_without_motors_n: f64,
}

impl PlantState {
    /// Distance each wheel has rolled, [left, right].
    pub fn wheel_travel_m(&self, track_width_m: f64) -> [f64; 2] {
        let half = 0.5 * track_width_m * self.yaw_rad;
        [self.x_m - half, self.x_m + half]
    }
}

/// The inclinometer's physics: `y = G_th th + G_A x''`, simulated exactly per step.
#[derive(Debug, Clone, Copy)]
struct InclinometerDynamics {
    g_theta: ZohSystem,
    g_accel: ZohSystem,
}

impl InclinometerDynamics {
    fn new(p: &InclinometerParams, h: f64) -> Result<Self, LtiError> {
        Ok(Self {
            g_theta: p.g_theta.build()?.zoh(h)?,
            g_accel: p.g_accel.build()?.zoh(h)?,
        })
    }
    fn output(&self, slope: f64, accel: f64) -> f64 {
        self.g_theta.output(slope) + self.g_accel.output(accel)
    }
    fn advance(&mut self, slope: f64, accel: f64) {
        self.g_theta.advance(slope);
        self.g_accel.advance(accel);
    }
    fn settle(&mut self, slope: f64) {
        self.g_theta.settle_at(slope);
        self.g_accel.settle_at(0.0);
    }
}

pub struct Plant {
    p: ChairParams,
    road: Road,
    wheelbase: Wheelbase,
    /// Where the chair stands now, and where that is (`[x, y, yaw]`).
    stance: Stance,
    stood_at: Option<[f64; 3]>,
    period_s: f64,
    h: f64,
    state: PlantState,
    incl: [InclinometerDynamics; 2],
    /// An identification bench moving the chair instead of its wheels.
    rig: Option<Rig>,
    /// The frame pitching about the rear axle (a scenario's `[tip]`).
    pitch: Option<Pitch>,
    /// Periods advanced so far (time is derived from it, never accumulated).
    periods: u64,
}

impl Plant {
    pub fn new(
        p: &ChairParams,
        incl: [&InclinometerParams; 2],
        road: Road,
        period_s: f64,
    ) -> Result<Self, LtiError> {
        let substeps = p.substeps.max(1);
        let h = period_s / f64::from(substeps);
        let mut plant = Self {
            p: p.clone(),
            road,
            wheelbase: Self::wheelbase_of(p),
            stance: Stance::default(),
            stood_at: None,
            period_s,
            h,
            state: PlantState::default(),
            incl: [
                InclinometerDynamics::new(incl[0], h)?,
                InclinometerDynamics::new(incl[1], h)?,
            ],
            rig: None,
            pitch: None,
            periods: 0,
        };
        plant.stand();
        plant.state.world_x_m = 0.0;
        plant.state.caster_load_n = f64::NAN;
        plant.state.caster_load_without_motors_n = f64::NAN;
        let th = plant.state.slope_rad;
        plant.incl.iter_mut().for_each(|s| s.settle(th));
        Ok(plant)
    }

    /// Let the frame pitch about the rear axle when the casters unload,
    /// by the real setup `tip`.
    pub fn with_tip(mut self, tip: &TipParams) -> Self {
        self.pitch = Some(Pitch::new(tip));
        // The chair as built has this setup (what the person feels by).
        self.p.setup = *tip;
        self.wheelbase = Self::wheelbase_of(&self.p);
        // A new wheelbase stands anew.
        self.stood_at = None;
        self.stand();
        let th = self.state.slope_rad;
        self.incl.iter_mut().for_each(|s| s.settle(th));
        self
    }

    fn wheelbase_of(p: &ChairParams) -> Wheelbase {
        Wheelbase {
            rear_radius_m: p.wheel_radius_m,
            caster_radius_m: p.setup.caster_radius_m,
            base_m: p.setup.caster_base_m,
        }
    }

    /// Stand the chair where it is now (its stance and the slope it reads).
    /// A chair that has not moved (at rest, braked: a third of a trial's
    /// ticks) stands as it stood: the stance is a function of where it is.
    fn stand(&mut self) {
        let s = &mut self.state;
        let at = [s.world_x_m, s.world_y_m, s.yaw_rad];
        let same = self
            .stood_at
            .is_some_and(|was| was.iter().zip(at).all(|(a, b)| a.to_bits() == b.to_bits()));
        if !same {
            self.stance = self
                .road
                .stance(&self.wheelbase, s.world_x_m, s.world_y_m, s.yaw_rad);
            self.stood_at = Some(at);
        }
        s.slope_rad = self.stance.frame_rad;
        s.path_rad = self.stance.path_rad;
        s.roll_rad = self.stance.roll_rad;
    }

    /// Clamp the chair on an identification bench: from now on the bench,
    /// not the wheels, moves it (at rest and level until the bench starts).
    pub fn with_rig(mut self, rig: Rig) -> Self {
        self.rig = Some(rig);
        self.state.slope_rad = 0.0;
        self.incl.iter_mut().for_each(|s| s.settle(0.0));
        self
    }

    /// Ground truth as the message the plant service publishes.
    pub fn truth_message(&self, tick: u64, stamp_ns: u64) -> msgs::PlantTruth {
        use msgs::{Header, Message, PlantTruth};
        let s = self.state();
        PlantTruth {
            header: Header::new(PlantTruth::VERSION, tick, stamp_ns),
            x_m: s.x_m,
            v_mps: s.v_mps,
            a_mps2: s.a_mps2,
            slope_rad: s.slope_rad,
            yaw_rad: s.yaw_rad,
            yaw_rate_radps: s.yaw_rate_radps,
            world_x_m: s.world_x_m,
            world_y_m: s.world_y_m,
            tau_h_left_nm: s.tau_h_nm[0],
            tau_h_right_nm: s.tau_h_nm[1],
            tau_m_left_nm: s.tau_m_nm[0],
            tau_m_right_nm: s.tau_m_nm[1],
            brake: u8::from(s.brake),
            hands_on: u8::from(s.hands_on),
            _reserved: [0; 6],
            pitch_rad: s.pitch_rad,
            caster_load_n: s.caster_load_n,
            caster_load_without_motors_n: s.caster_load_without_motors_n,
        }
    }

    pub fn state(&self) -> &PlantState {
        &self.state
    }

    pub fn params(&self) -> &ChairParams {
        &self.p
    }

    /// Noise-free inclinometer outputs now.
    pub fn inclinometer_outputs(&self) -> [f64; 2] {
        let s = &self.state;
        [
            self.incl[0].output(s.slope_rad, s.a_mps2),
            self.incl[1].output(s.slope_rad, s.a_mps2),
        ]
    }

    /// The rims' torque that lifts the front now, by the real setup and
    /// eq. (2) (infinite without a tip model, and once the front is up the
    /// person holds what they have).
    fn lift_torque_nm(&self) -> f64 {
        if self.pitch.is_none() {
            return f64::INFINITY;
        }
        let (p, s) = (&self.p, &self.state);
        let d = p.setup.com_ahead_of_axle_m;
        caster_load_n(p, d, s.slope_rad, s.v_mps, 0.0) / lift_per_nm(p)
    }

    /// Sample the human at the current instant (call once after construction).
    pub fn start(&mut self, human: &mut dyn Human) {
        human.see_heading(self.state.yaw_rad, self.state.yaw_rate_radps);
        human.feel_front(self.lift_torque_nm());
        self.state.tau_h_nm = human.torque(self.state.t_s, self.state.v_mps);
        self.state.hands_on = human.hands_on();
    }

    /// Advance one control period with the motor driver's input held.
    pub fn advance(&mut self, input: DriveInput, human: &mut dyn Human) {
        let p = self.p.clone();
        let (r, g, m) = (p.wheel_radius_m, p.gravity_mps2, p.mass_kg);
        // The driver's own protection: no drive torque with the brake closed or on garbage.
        let valid = input.tau_m_nm.iter().all(|t| t.is_finite());
        let brake = input.brake || !valid;
        let tau_m = if brake { [0.0; 2] } else { input.tau_m_nm };
        if self.rig.is_some() {
            return self.advance_on_rig(tau_m, brake, human);
        }
        let substeps = (self.period_s / self.h).round() as u32;
        let mut tau_h = self.state.tau_h_nm;
        let (d, h_com) = (p.setup.com_ahead_of_axle_m, p.setup.com_above_axle_m);
        for i in 0..substeps {
            let s = &mut self.state;
            let st = self.stance;
            let th = st.frame_rad;
            // Gravity along the rear axle's path: its own grade, and the
            // front's share of the weight lifted as the frame turns (the
            // casters climbing onto a ramp or a lip).
            let grade_sin = st.path_rad.sin() + (d * th.cos() - h_com * th.sin()) * st.frame_per_m;
            let tau = [tau_h[0] + tau_m[0], tau_h[1] + tau_m[1]];
            let f_drive = (tau[0] + tau[1]) / r - m * g * grade_sin;
            let mut cap = p.rolling_mu * m * g * st.path_rad.cos();
            if brake {
                cap += p.brake_torque_nm / r;
            }
            let step = longitudinal_step(m, p.viscous_nspm, f_drive, cap, s.v_mps, self.h);
            let moment = 0.5 * p.track_width_m * (tau[1] - tau[0]) / r;
            let (w, dyaw) = if brake && step.v == 0.0 {
                (0.0, 0.0)
            } else {
                yaw_step(
                    p.yaw_inertia_kgm2,
                    p.yaw_damping_nms,
                    moment,
                    s.yaw_rate_radps,
                    self.h,
                )
            };
            // What the frame puts on the wheels reacts on it: the hands
            // and motors, or with the brake closed what holds the chair.
            let (tau_frame, tau_motors) = if brake {
                // The brake's torque: what stops the chair and holds it.
                (r * m * (g * grade_sin + step.a), 0.0)
            } else {
                (tau[0] + tau[1], tau_m[0] + tau_m[1])
            };
            let yaw_mid = s.yaw_rad + 0.5 * dyaw;
            // The axle's path climbs: it covers less ground than it rolls.
            let ground_m = step.dx * st.path_rad.cos();
            s.world_x_m += ground_m * yaw_mid.cos();
            s.world_y_m += ground_m * yaw_mid.sin();
            s.x_m += step.dx;
            s.v_mps = step.v;
            s.a_mps2 = step.a;
            s.yaw_rad += dyaw;
            s.yaw_rate_radps = w;
            self.stand();
            let s = &mut self.state;
            let now = self.stance;
            if let Some(pitch) = &mut self.pitch {
                // The rear axle's path turning up (a crease under the rear
                // wheels): its acceleration across the path.
                let a_normal = step.v * (now.path_rad - st.path_rad) / self.h;
                pitch.step(
                    m,
                    g,
                    [th, now.frame_rad],
                    now.path_rad,
                    [step.a, a_normal],
                    tau_frame,
                    tau_motors,
                    r,
                    self.h,
                );
                s.pitch_rad = pitch.pitch_rad;
                s.caster_load_n = pitch.caster_load_n;
                s.caster_load_without_motors_n = pitch.load_without_motors_n;
            }
            // The inclinometers are on the frame: a lifted front reads as a steeper slope.
            for sensor in &mut self.incl {
                sensor.advance(now.frame_rad + s.pitch_rad, step.a);
            }
            s.t_s = (self.periods as f64 + f64::from(i + 1) / f64::from(substeps)) * self.period_s;
            // The human is sampled once per instant; the last sample is the next period's first.
            let lift_nm = self.lift_torque_nm();
            let s = &mut self.state;
            human.see_heading(s.yaw_rad, s.yaw_rate_radps);
            human.feel_front(lift_nm);
            tau_h = human.torque(s.t_s, s.v_mps);
        }
        self.periods += 1;
        let s = &mut self.state;
        s.tau_h_nm = tau_h;
        s.tau_m_nm = tau_m;
        s.brake = brake;
        s.hands_on = human.hands_on();
    }

    /// One period on the bench: its motion held over the period, integrated
    /// exactly; the wheels' torques move nothing.
    fn advance_on_rig(&mut self, tau_m: [f64; 2], brake: bool, human: &mut dyn Human) {
        let t0 = self.periods as f64 * self.period_s;
        let s = self.state;
        let Some(rig) = self.rig.as_mut() else {
            return;
        };
        let m = rig.motion(t0, s.x_m, s.v_mps);
        let substeps = (self.period_s / self.h).round() as u32;
        let h = self.h;
        let mut tau_h = s.tau_h_nm;
        for i in 0..substeps {
            for sensor in &mut self.incl {
                sensor.advance(m.slope_rad, m.a_mps2);
            }
            let s = &mut self.state;
            s.x_m += s.v_mps * h + 0.5 * m.a_mps2 * h * h;
            s.v_mps += m.a_mps2 * h;
            s.t_s = (self.periods as f64 + f64::from(i + 1) / f64::from(substeps)) * self.period_s;
            human.see_heading(s.yaw_rad, s.yaw_rate_radps);
            tau_h = human.torque(s.t_s, s.v_mps);
        }
        self.periods += 1;
        let s = &mut self.state;
        s.world_x_m = s.x_m;
        s.a_mps2 = m.a_mps2;
        s.slope_rad = m.slope_rad;
        s.tau_h_nm = tau_h;
        s.tau_m_nm = tau_m;
        s.brake = brake;
        s.hands_on = human.hands_on();
    }
}

#[cfg(test)]
mod tests;
