//! Relay auto-tuning on the device (Åström & Hägglund 1984), from nothing but the firmware's
//! own temperature estimate: no plant model, no bias found on a model. `no_std`, `f32`.
//!
//! The drive switches between `bias + d` and `bias − d` when the estimate crosses `setpoint
//! ∓ ε`. The bias starts at the drive the loop held when tuning began and is corrected after
//! every cycle by the asymmetry of its halves, `bias += d·(t_heat − t_cool)/(t_heat + t_cool)/2`
//! (a bias too low to hold the setpoint makes the heating half longer), and by `d/2` toward
//! the stuck side whenever a half-cycle lasts 30 s (a bias so far off that `bias ± d` cannot
//! cross the setpoint), until four cycles in a row are symmetric within 5 %. Their mean half peak-to-peak amplitude `a` and period `T_u`
//! give the ultimate gain `K_u = 4d/(π√(a² − ε²))` and the Tyreus-Luyben PID `K = K_u/2.2`,
//! `T_i = 2.2 T_u`, `T_d = T_u/6.3`.

/// What a finished experiment measured and the gains it gives.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Tuned {
    /// The bias the experiment settled on (the drive that holds the setpoint).
    pub bias: f32,
    /// Mean half peak-to-peak amplitude, K.
    pub amplitude_k: f32,
    /// Mean period, s.
    pub period_s: f32,
    /// Ultimate gain, per kelvin.
    pub ultimate_gain: f32,
    /// Tyreus-Luyben K.
    pub kp: f32,
    /// Tyreus-Luyben T_i, s.
    pub ti: f32,
    /// Tyreus-Luyben T_d, s.
    pub td: f32,
}

/// One step of the experiment.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Outcome {
    /// Still oscillating: this step's drive.
    Running(f32),
    /// Done.
    Done(Tuned),
    /// No usable oscillation (40 cycles without four symmetric ones, or 40 bias shifts of
    /// a stuck half-cycle).
    Failed,
}

/// The experiment's state.
#[derive(Debug, Clone, PartialEq)]
pub struct RelayTuner {
    d: f32,
    eps: f32,
    bias: f32,
    period_s: f32,
    heating: bool,
    /// Steps in the current half-cycle.
    since: u32,
    /// The last heating half-cycle's length, steps.
    t_heat: u32,
    y_max: f32,
    y_min: f32,
    cycles: u16,
    shifts: u16,
    /// Symmetric cycles in a row, and their amplitudes and periods.
    symmetric: usize,
    amps: [f32; 4],
    periods: [f32; 4],
}

impl RelayTuner {
    /// An experiment with relay amplitude `d` (0 < d ≤ 0.5), hysteresis `eps` (> 0, K),
    /// starting from the drive `bias` (clamped so that `bias ± d` stays within ±1), for a
    /// loop stepping every `period_s`; `None` for values out of range.
    pub fn new(d: f32, eps: f32, bias: f32, period_s: f32) -> Option<Self> {
        if !(d > 0.0 && d <= 0.5 && eps > 0.0 && eps < 1.0 && period_s > 0.0) || bias.is_nan() {
            return None;
        }
        Some(Self {
            d,
            eps,
            bias: bias.clamp(-1.0 + d, 1.0 - d),
            period_s,
            heating: true,
            since: 0,
            t_heat: 0,
            y_max: f32::NEG_INFINITY,
            y_min: f32::INFINITY,
            cycles: 0,
            shifts: 0,
            symmetric: 0,
            amps: [0.0; 4],
            periods: [0.0; 4],
        })
    }

    /// One step with the temperature estimate `y` and the setpoint.
    pub fn update(&mut self, y: f32, setpoint_c: f32) -> Outcome {
        self.since += 1;
        self.y_max = self.y_max.max(y);
        self.y_min = self.y_min.min(y);
        if self.heating && y > setpoint_c + self.eps {
            self.heating = false;
            self.t_heat = self.since;
            self.since = 0;
        } else if !self.heating && y < setpoint_c - self.eps {
            self.heating = true;
            let (th, tc) = (self.t_heat as f32, self.since as f32);
            self.since = 0;
            self.cycles += 1;
            // the first cycle starts wherever the loop was: not measured
            if self.cycles > 1 {
                let asym = (th - tc) / (th + tc);
                let amp = 0.5 * (self.y_max - self.y_min);
                if asym.abs() <= 0.05 {
                    self.amps[self.symmetric % 4] = amp;
                    self.periods[self.symmetric % 4] = (th + tc) * self.period_s;
                    self.symmetric += 1;
                } else {
                    self.symmetric = 0;
                    let lim = 1.0 - self.d;
                    self.bias = (self.bias + 0.5 * self.d * asym).clamp(-lim, lim);
                }
            }
            self.y_max = f32::NEG_INFINITY;
            self.y_min = f32::INFINITY;
            if self.symmetric >= 4 {
                return self.finish();
            }
            if self.cycles > 40 {
                return Outcome::Failed;
            }
        }
        if self.since as f32 * self.period_s >= 30.0 {
            // stuck: the relay cannot cross the setpoint from this bias
            self.shifts += 1;
            if self.shifts > 40 {
                return Outcome::Failed;
            }
            let lim = 1.0 - self.d;
            let shift = if self.heating { 0.5 } else { -0.5 } * self.d;
            self.bias = (self.bias + shift).clamp(-lim, lim);
            self.since = 0;
            self.symmetric = 0;
        }
        Outcome::Running(if self.heating {
            self.bias + self.d
        } else {
            self.bias - self.d
        })
    }

    fn finish(&self) -> Outcome {
        let a = self.amps.iter().sum::<f32>() / 4.0;
        let tu = self.periods.iter().sum::<f32>() / 4.0;
        let a_eff2 = a * a - self.eps * self.eps;
        if !(a_eff2 > 0.0 && tu > 0.0) {
            return Outcome::Failed;
        }
        let ku = 4.0 * self.d / (core::f32::consts::PI * sqrt(a_eff2));
        Outcome::Done(Tuned {
            bias: self.bias,
            amplitude_k: a,
            period_s: tu,
            ultimate_gain: ku,
            kp: ku / 2.2,
            ti: 2.2 * tu,
            td: tu / 6.3,
        })
    }
}

/// √x in `f32` without `std` (Newton from the exponent's half; x ≥ 0).
fn sqrt(x: f32) -> f32 {
    if x <= 0.0 {
        return 0.0;
    }
    let mut r = f32::from_bits((x.to_bits() >> 1) + 0x1fc0_0000);
    for _ in 0..4 {
        r = 0.5 * (r + x / r);
    }
    r
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sqrt_matches_the_library() {
        for x in [1e-30f32, 1e-6, 0.25, 1.0, 2.0, 1e6, 3e30] {
            assert!((sqrt(x) / x.sqrt() - 1.0).abs() < 1e-6, "{x}");
        }
        assert_eq!(sqrt(0.0), 0.0);
    }

    /// A first-order plant with dead time `y' = (k·u + y0 − y)/τ`, relay-tuned: the bias
    /// found holds the setpoint, and `K_u`, `T_u` are those of the describing function.
    #[test]
    fn finds_the_bias_and_the_oscillation_of_a_known_plant() {
        let (k, tau, dead, h) = (10.0f32, 8.0f32, 0.5f32, 0.01f32);
        let (y0, sp) = (25.0f32, 20.0f32);
        // the bias that holds 20 °C: k·u = sp − y0
        let want_bias = (sp - y0) / k;
        // started 0.05 off the holding drive (adapted by the asymmetry), and from zero (by
        // the stuck-side shifts first)
        for start in [want_bias + 0.05, 0.0] {
            let mut t = RelayTuner::new(0.1, 0.005, start, h).unwrap();
            let mut y = sp;
            let lag = (dead / h) as usize;
            let mut pipe = vec![0.0f32; lag];
            let mut out = None;
            for i in 0..1_000_000 {
                let u = match t.update(y, sp) {
                    Outcome::Running(u) => u,
                    Outcome::Done(r) => {
                        out = Some(r);
                        break;
                    }
                    Outcome::Failed => panic!("failed at {i}"),
                };
                pipe.push(u);
                let ud = pipe.remove(0);
                y += h * (k * ud + y0 - y) / tau;
            }
            let r = out.expect("done");
            assert!((r.bias - want_bias).abs() < 0.01, "{r:?}");
            // a relay on k·e^(−θs)/(τs + 1): half-period ≈ θ + τ·ln(...), amplitude ≈
            // k·d·(1 − e^(−θ/τ)) + ε for a small θ/τ
            let amp = k * 0.1 * (1.0 - (-dead / tau).exp()) + 0.005;
            assert!((r.amplitude_k - amp).abs() < 0.1 * amp, "{r:?} vs {amp}");
            assert!(
                r.period_s > 4.0 * dead && r.period_s < 4.0 * dead + 1.0,
                "{r:?}"
            );
            assert!((r.kp - r.ultimate_gain / 2.2).abs() < 1e-6);
        }
    }

    #[test]
    fn refuses_bad_settings_and_fails_without_an_oscillation() {
        assert!(RelayTuner::new(0.0, 0.005, 0.0, 0.01).is_none());
        assert!(RelayTuner::new(0.6, 0.005, 0.0, 0.01).is_none());
        assert!(RelayTuner::new(0.1, 0.0, 0.0, 0.01).is_none());
        assert!(RelayTuner::new(0.1, 0.005, f32::NAN, 0.01).is_none());
        // a temperature that never moves: fails after 40 shifts of 30 s
        let mut t = RelayTuner::new(0.1, 0.005, 0.0, 0.01).unwrap();
        let mut steps = 0;
        while let Outcome::Running(_) = t.update(19.0, 20.0) {
            steps += 1;
        }
        assert!((122_990..=123_010).contains(&steps), "{steps}");
    }
}
