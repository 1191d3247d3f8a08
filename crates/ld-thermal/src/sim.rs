//! Fixed-step closed-loop simulation: the firmware step at the control period, the plant by
//! RK4 substeps in between, the sensor chain (thermistor → bridge → in-amp → difference with
//! the DAC setpoint → ADC with noise and oversampling) between them.
use core_math::pid::{AntiWindup, PidParams};
use core_math::rng::FastNormal;
use core_math::validate::ParamGuard;

use crate::Error;
use crate::components::{Adc, Bridge, Dac, Thermistor};
use crate::firmware::{Calibration, Controller, Direction, DitheredPwm, Firmware, PwmTimer};
use crate::plant::{PlantParams, PlantState};

/// The settling band of the targets, °C.
pub const BAND_C: f64 = 0.03;

/// The controller to run.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum ControllerKind {
    /// Positional PID with anti-windup (back-calculation), derivative filter (N = 10),
    /// derivative on measurement: the default.
    Pid,
    /// Incremental PID (same gains).
    Incremental,
    /// On-off with ±0.02 °C hysteresis.
    OnOff,
    /// Proportional only (the PID's K).
    P,
    /// The paper's eq. (6) literally: derivative on the error, no filter, no anti-windup.
    Paper,
}

impl std::str::FromStr for ControllerKind {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "pid" => Ok(Self::Pid),
            "incremental" => Ok(Self::Incremental),
            "onoff" => Ok(Self::OnOff),
            "p" => Ok(Self::P),
            "paper" => Ok(Self::Paper),
            o => Err(format!(
                "unknown controller `{o}` (pid, incremental, onoff, p, paper)"
            )),
        }
    }
}

/// PID gains: K in drive per kelvin (drive 1 = full PWM), T_i and T_d in seconds
/// (`ti = None`: no integral).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Gains {
    /// Proportional gain, 1/K.
    pub kp: f64,
    /// Integral time, s.
    pub ti: Option<f64>,
    /// Derivative time, s.
    pub td: f64,
}

/// Everything a run needs (defaults in [`SimConfig::new`]); [`ParamGuard::check`] validates
/// it into the [`Simulation`] that [`simulate`] runs.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct SimConfig {
    /// Setpoint, °C.
    pub setpoint_c: f64,
    /// Ambient, °C.
    pub ambient_c: f64,
    /// Initial temperature of every node, °C.
    pub initial_c: f64,
    /// Simulated time, s.
    pub duration_s: f64,
    /// Control period, s.
    pub control_period_s: f64,
    /// Plant RK4 substeps per control period.
    pub substeps: usize,
    /// Ambient disturbance: (amplitude °C, period s) of a sinusoid.
    pub ambient_wave: Option<(f64, f64)>,
    /// Noise seed.
    pub seed: u64,
    /// The controller.
    pub controller: ControllerKind,
    /// Its gains.
    pub gains: Gains,
    /// The plant.
    pub plant: PlantParams,
    /// The thermistor.
    pub thermistor: Thermistor,
    /// Bridge and in-amp.
    pub bridge: Bridge,
    /// ADC.
    pub adc: Adc,
    /// Setpoint DAC.
    pub dac: Dac,
    /// PWM timer counts per period (MSP430 at 8 MHz, 20 kHz PWM: 400).
    pub pwm_period: u16,
    /// PWM frequency, Hz (sets the dithering periods per control step).
    pub pwm_hz: f64,
    /// Trace sampling interval, s.
    pub trace_interval_s: f64,
    /// Setpoint weight b of the proportional term (PID and incremental).
    pub setpoint_weight: f64,
}

impl SimConfig {
    /// Defaults: ambient 25 °C, start at ambient, 300 s, control period 10 ms, plant substep
    /// ≤ 10 ms, no ambient wave, seed 1, positional PID, the default components, PWM 400
    /// counts at 20 kHz, trace every second. `gains` must be given (see [`crate::tune`]).
    pub fn new(setpoint_c: f64, gains: Gains) -> Self {
        Self {
            setpoint_c,
            ambient_c: 25.0,
            initial_c: 25.0,
            duration_s: 300.0,
            control_period_s: 0.01,
            substeps: 1,
            ambient_wave: None,
            seed: 1,
            controller: ControllerKind::Pid,
            gains,
            plant: PlantParams::default(),
            thermistor: Thermistor::DEFAULT,
            bridge: Bridge::default(),
            adc: Adc::default(),
            dac: Dac::default(),
            pwm_period: 400,
            pwm_hz: 20_000.0,
            trace_interval_s: 1.0,
            setpoint_weight: 1.0,
        }
    }

    /// Checks the configuration, including the plant and that the setpoint is reachable in
    /// steady state with at most 90 % drive at this ambient.
    fn validate(&self) -> Result<(), Error> {
        self.plant.validate()?;
        let finite = |name: &'static str, v: f64| {
            if v.is_finite() {
                Ok(())
            } else {
                Err(Error::InvalidParameter {
                    name,
                    value: v,
                    reason: "must be finite",
                })
            }
        };
        finite("setpoint", self.setpoint_c)?;
        finite("ambient", self.ambient_c)?;
        finite("initial", self.initial_c)?;
        if !(self.duration_s.is_finite() && self.duration_s > 0.0) {
            return Err(Error::InvalidParameter {
                name: "duration",
                value: self.duration_s,
                reason: "must be finite and > 0",
            });
        }
        if !(self.control_period_s.is_finite()
            && self.control_period_s > 0.0
            && self.control_period_s <= 1.0)
        {
            return Err(Error::InvalidParameter {
                name: "control_period",
                value: self.control_period_s,
                reason: "must be in (0, 1] s",
            });
        }
        if self.substeps == 0 || self.control_period_s / self.substeps as f64 > 0.1 {
            return Err(Error::InvalidParameter {
                name: "substeps",
                value: self.substeps as f64,
                reason: "the plant step (control period / substeps) must be ≤ 0.1 s",
            });
        }
        let g = &self.gains;
        if !(g.kp.is_finite() && g.kp >= 0.0 && g.td.is_finite() && g.td >= 0.0) {
            return Err(Error::InvalidParameter {
                name: "gains",
                value: g.kp,
                reason: "kp and td must be finite and >= 0",
            });
        }
        if let Some(ti) = g.ti
            && !(ti.is_finite() && ti > 0.0)
        {
            return Err(Error::InvalidParameter {
                name: "ti",
                value: ti,
                reason: "must be finite and > 0",
            });
        }
        if !(-40.0..=100.0).contains(&self.ambient_c) {
            return Err(Error::InvalidParameter {
                name: "ambient",
                value: self.ambient_c,
                reason: "outside -40..100 °C",
            });
        }
        let (lo, hi) = self.plant.reachable(self.ambient_c, 0.9);
        if self.setpoint_c < lo || self.setpoint_c > hi {
            return Err(Error::Unreachable {
                setpoint_c: self.setpoint_c,
                ambient_c: self.ambient_c,
                coldest_c: lo,
                hottest_c: hi,
            });
        }
        Ok(())
    }

    /// The firmware for this configuration (calibration at the setpoint, controller, PWM).
    fn firmware(&self) -> Result<(Firmware, f64), Error> {
        let dac_code = self
            .dac
            .code_for(self.bridge.output_at(&self.thermistor, self.setpoint_c));
        let u_dac = self.dac.voltage(dac_code);
        let calibration = Calibration {
            setpoint_c: self.setpoint_c as f32,
            mid_code: self.adc.mid_code() as f32,
            volts_per_code: self.adc.lsb() as f32,
            volts_per_kelvin: self.bridge.sensitivity(&self.thermistor, self.setpoint_c) as f32,
        };
        let h = self.control_period_s as f32;
        let g = self.gains;
        let ti = g.ti.map_or(f32::INFINITY, |t| t as f32);
        let base = PidParams::new(g.kp as f32)
            .integral_time(ti)
            .derivative_time(g.td as f32)
            .sample_time(h)
            .output_limits(-1.0, 1.0);
        let tt = if g.td > 0.0 {
            (g.ti.unwrap_or(1.0) * g.td).sqrt()
        } else {
            g.ti.unwrap_or(1.0)
        } as f32;
        let modern = base
            .derivative_filter(10.0)
            .setpoint_weights(self.setpoint_weight as f32, 0.0)
            .anti_windup(AntiWindup::BackCalculation { tracking_time: tt });
        let map = |e: core_math::Error| Error::Math(e);
        let controller = match self.controller {
            ControllerKind::Pid => Controller::pid(modern.check().map_err(map)?),
            ControllerKind::Incremental => Controller::incremental(modern.check().map_err(map)?),
            ControllerKind::Paper => Controller::pid(
                base.setpoint_weights(1.0, 1.0)
                    .anti_windup(AntiWindup::None)
                    .check()
                    .map_err(map)?,
            ),
            ControllerKind::OnOff => Controller::OnOff {
                hysteresis: 0.02,
                last: 0.0,
            },
            ControllerKind::P => Controller::P { kp: g.kp as f32 },
        };
        let periods = (self.pwm_hz * self.control_period_s)
            .round()
            .clamp(1.0, 65535.0) as u16;
        let pwm = DitheredPwm {
            timer: PwmTimer {
                period: self.pwm_period,
            },
            periods_per_step: periods,
        };
        Ok((
            Firmware {
                calibration,
                controller,
                pwm,
                started: false,
            },
            u_dac,
        ))
    }
}

/// One trace sample.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct TracePoint {
    /// Time, s.
    pub t_s: f64,
    /// True diode (mount) temperature, °C.
    pub diode_c: f64,
    /// The firmware's estimate, °C.
    pub measured_c: f64,
    /// Heat-sink temperature, °C.
    pub sink_c: f64,
    /// Drive in [−1, 1] (positive heats).
    pub drive: f64,
    /// TEC current, A (positive cools).
    pub current_a: f64,
}

/// Figures of merit of a run, on the true diode temperature.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct Metrics {
    /// First time after which |T − T_set| ≤ 0.03 °C to the end; `None` if never.
    pub settling_time_s: Option<f64>,
    /// Mean |T − T_set| over the last 60 s (or the whole run if shorter).
    pub steady_state_error_c: f64,
    /// max |T − T_set| after settling (`None` if never settled).
    pub max_abs_error_after_settling_c: Option<f64>,
    /// Largest excursion past the setpoint in the direction of travel, °C (≥ 0).
    pub overshoot_c: f64,
    /// Temperature at the end, °C.
    pub final_c: f64,
}

/// A run's result.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct SimResult {
    /// Metrics.
    pub metrics: Metrics,
    /// Samples every `trace_interval_s`.
    pub trace: Vec<TracePoint>,
}

impl ParamGuard for SimConfig {
    type Checked = Simulation;
    type Error = Error;
    /// Every value finite and in range, the plant valid, the setpoint reachable.
    fn check(self) -> Result<Simulation, Error> {
        self.validate()?;
        Ok(Simulation(self))
    }
}

/// A validated [`SimConfig`]: only its [`ParamGuard::check`] makes one.
#[derive(Debug, Clone, PartialEq)]
pub struct Simulation(SimConfig);

impl Simulation {
    /// The configuration.
    pub fn config(&self) -> &SimConfig {
        &self.0
    }

    /// The firmware this run flashes (calibration at the setpoint, controller, PWM) and the
    /// setpoint DAC's voltage.
    pub fn firmware(&self) -> Result<(Firmware, f64), Error> {
        self.0.firmware()
    }
}

/// Runs the closed loop.
pub fn simulate(sim: &Simulation) -> Result<SimResult, Error> {
    let cfg = sim.config();
    let (mut fw, u_dac) = cfg.firmware()?;
    let mut rng = FastNormal::new(cfg.seed);
    let mut s = PlantState::uniform(cfg.initial_c);
    let h = cfg.control_period_s;
    let dt = h / cfg.substeps as f64;
    let steps = (cfg.duration_s / h).round() as usize;
    let trace_every = ((cfg.trace_interval_s / h).round() as usize).max(1);
    let sp = cfg.setpoint_c;
    let dir = (sp - cfg.initial_c).signum();
    let tail_from = steps.saturating_sub((60.0 / h).round() as usize);
    let (mut last_violation, mut max_since) = (None::<usize>, 0.0f64);
    let (mut tail_sum, mut tail_n, mut overshoot) = (0.0, 0usize, 0.0f64);
    let mut trace = Vec::with_capacity(steps / trace_every + 1);
    for k in 0..steps {
        let t = k as f64 * h;
        let ambient = cfg.ambient_c
            + cfg
                .ambient_wave
                .map_or(0.0, |(a, p)| a * (std::f64::consts::TAU * t / p).sin());
        // sensor chain → firmware
        let u_s = cfg.bridge.output_at(&cfg.thermistor, s.sensor);
        let code = cfg.adc.read(u_s - u_dac, &mut rng);
        let (cmd, u) = fw.step(code as f32);
        let duty = f64::from(fw.pwm.mean_duty(cmd.compare, cmd.extra));
        let drive = match cmd.direction {
            Direction::Heat => duty,
            Direction::Cool => -duty,
            Direction::Off => 0.0,
        };
        if k % trace_every == 0 {
            trace.push(TracePoint {
                t_s: t,
                diode_c: s.mount,
                measured_c: f64::from(fw.calibration.temperature(code as f32)),
                sink_c: s.sink,
                drive: f64::from(u),
                current_a: cfg.plant.current(drive, &s),
            });
        }
        for _ in 0..cfg.substeps {
            s = cfg.plant.step(&s, drive, ambient, dt);
        }
        // metrics on the state at the end of the step (time (k + 1)·h)
        let e = s.mount - sp;
        if e.abs() > BAND_C {
            last_violation = Some(k);
            max_since = 0.0;
        } else {
            max_since = max_since.max(e.abs());
        }
        overshoot = overshoot.max(e * dir);
        if k >= tail_from {
            tail_sum += e.abs();
            tail_n += 1;
        }
    }
    let settled = match last_violation {
        None => Some(0.0),
        Some(k) if k + 1 < steps => Some((k + 1) as f64 * h),
        Some(_) => None,
    };
    Ok(SimResult {
        metrics: Metrics {
            settling_time_s: settled,
            steady_state_error_c: tail_sum / tail_n.max(1) as f64,
            max_abs_error_after_settling_c: settled.map(|_| max_since),
            overshoot_c: if dir == 0.0 { 0.0 } else { overshoot.max(0.0) },
            final_c: s.mount,
        },
        trace,
    })
}
