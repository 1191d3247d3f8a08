//! The automatic illumination loop: core-math's PI on the meter reading, in logarithms.
//!
//! The returned amplitude is proportional to the illumination power, so the plant from
//! `ln p` to `ln reading` is a unit gain with one frame of delay (the power set after frame k
//! lights frame k + 1). The PI therefore runs on `y = ln(reading)`, `r = ln(target)` and
//! outputs `u = ln p`, which makes its gains independent of the scene's brightness: the same
//! tuning settles a dark far target and a bright near one alike. Output limits are the
//! driver's range, a rate limit caps a frame's change, clamping anti-windup keeps the integral
//! from running away while the power sits at a limit (a target too dark for full power).
use core_math::pid::{AntiWindup, Pid, PidParams};

use crate::Error;
use crate::driver::IlluminationDriver;
use crate::meter::{Meter, MeterContext};
use crate::sensor::Frame;

/// Loop parameters. Defaults: target 400 LSB (a quarter of the amplitude that saturates a
/// sample, leaving headroom for brighter parts of the scene), K = 0.25, integral gain 0.3 per frame
/// (`T_i = K/0.3` frames), at most ±0.25 in `ln p` per frame (×1.28).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct AisParams {
    /// Target reading, LSB.
    pub target: f64,
    /// Proportional gain on `ln` error.
    pub kp: f64,
    /// Integral gain per frame on `ln` error.
    pub ki: f64,
    /// Maximum |Δ ln p| per frame.
    pub max_step: f64,
}

impl Default for AisParams {
    fn default() -> Self {
        Self {
            target: 400.0,
            kp: 0.25,
            ki: 0.3,
            max_step: 0.25,
        }
    }
}

impl AisParams {
    /// Every gain, the target and the step limit finite and > 0 (the error names the first
    /// that is not).
    pub(crate) fn validate(&self) -> Result<(), Error> {
        for (name, value) in [
            ("target", self.target),
            ("kp", self.kp),
            ("ki", self.ki),
            ("max_step", self.max_step),
        ] {
            core_math::validate::positive(value).map_err(|reason| Error::InvalidParameter {
                name,
                value,
                reason,
            })?;
        }
        Ok(())
    }
}

/// The running loop.
#[derive(Debug, Clone)]
pub struct Ais {
    pid: Pid<f64>,
    meter: Meter,
    ctx: MeterContext,
    target: f64,
    started: bool,
}

impl Ais {
    /// A loop for a driver whose range is `range`, metering with `meter`; `saturation_amplitude`
    /// is the sensor's amplitude at which a sample clips.
    pub fn new(
        params: AisParams,
        meter: Meter,
        range: (f64, f64),
        saturation_amplitude: f64,
    ) -> Result<Self, Error> {
        params.validate()?;
        if !(range.0 > 0.0 && range.0 < range.1) {
            return Err(Error::InvalidParameter {
                name: "range",
                value: range.0,
                reason: "need 0 < min < max",
            });
        }
        let prm = PidParams::new(params.kp)
            .integral_time(params.kp / params.ki)
            .sample_time(1.0)
            .output_limits(range.0.ln(), range.1.ln())
            .rate_limit(params.max_step)
            .anti_windup(AntiWindup::Clamping)
            .check()?;
        Ok(Self {
            pid: Pid::new(prm),
            meter,
            ctx: MeterContext::new(params.target, saturation_amplitude)?,
            target: params.target,
            started: false,
        })
    }

    /// What the loop meters with: its target and the sensor's clip level.
    pub fn context(&self) -> &MeterContext {
        &self.ctx
    }

    /// Meters `frame`, updates the power through `driver`; returns (reading, applied power).
    pub fn step<D: IlluminationDriver>(
        &mut self,
        frame: &Frame,
        driver: &mut D,
    ) -> Result<(f64, f64), D::Error> {
        let reading = self.meter.read(frame, &self.ctx);
        let y = reading.max(1.0).ln();
        let r = self.target.ln();
        if !self.started {
            // bumpless start from the power the driver has now
            self.started = true;
            let p = driver.power()?;
            self.pid.track(p.ln(), r, y);
        }
        let u = self.pid.update(r, y);
        let applied = driver.set_power(u.exp())?;
        Ok((reading, applied))
    }
}
