//! The firmware's protections: `no_std`, allocation-free, `f32`, one call per control step.
//!
//! The control loop reads only the error channel (`U_s − U_DAC` around mid-scale), which
//! cannot tell an open thermistor ("very cold": full heating) from a cold mount, and which
//! clips a few kelvin from the setpoint. The protections therefore read three more ADC
//! channels, as commercial TEC controllers do ([`Inputs`]): the thermistor's divider node
//! (its absolute temperature, and open and short circuits), the TEC current through a shunt
//! amplifier, and the supply through a divider. Each check is a state with a latched
//! [`Fault`]; on any fault the drive is off, the H-bridge open and the laser interlock
//! released, until [`Protection::clear`] (a command) clears it: a condition that persists
//! trips again.
//!
//! | check | trips when | default |
//! |---|---|---|
//! | thermistor open | the thermistor's resistance above `open_ohm` for `samples` steps | 300 kΩ (below −34 °C for the default NTC) |
//! | thermistor short | below `short_ohm` for `samples` steps | 250 Ω (above 140 °C) |
//! | over-/under-temperature | the absolute temperature outside `min_c..max_c` for `samples` steps | −10..50 °C |
//! | thermal runaway | under saturated drive toward the setpoint, from more than `watch_band_c` away, the error shrinks by less than `progress_c` within `watch_period_s` | 1 °C, 0.5 °C in 20 s |
//! | wrong sign | in such a watch, the error grows by more than `wrong_sign_c` (a reversed TEC) | 0.5 °C |
//! | TEC open | drive at least `open_drive` but \|I\| below `open_current_a` for `samples` steps | 0.2, 0.05 A |
//! | over-current | \|I\| above 1.25 × the direction's current limit for `samples` steps | |
//! | supply low | the supply below `min_supply_v` for `samples` steps | 4.0 V |
//!
//! Besides the faults, [`Protection::limit`] bounds the drive every step: a soft-start ramp
//! (from zero to full drive over `soft_start_s` after start and after a clear), separate
//! heating and cooling current limits (the drive scaled by `limit / |I|` when the measured
//! current exceeds it; the TEC1-12706's 6 A by default), and a TEC voltage limit (the drive
//! at most `max_tec_v / V_supply`; its 15.4 V).

/// The protections' parameters (defaults in [`Limits::default`]).
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "std", derive(serde::Serialize, serde::Deserialize))]
pub struct Limits {
    /// Lowest allowed diode temperature, °C.
    pub min_c: f32,
    /// Highest allowed diode temperature, °C.
    pub max_c: f32,
    /// Thermistor resistance above which it counts as open, Ω.
    pub open_ohm: f32,
    /// Thermistor resistance below which it counts as shorted, Ω.
    pub short_ohm: f32,
    /// Consecutive steps a condition must hold before it trips (noise immunity).
    pub samples: u16,
    /// Distance from the setpoint beyond which saturated drive is watched, K.
    pub watch_band_c: f32,
    /// |drive| from which the drive counts as saturated.
    pub watch_drive: f32,
    /// How long a watch lasts, s.
    pub watch_period_s: f32,
    /// How much a watch's error must shrink within its period, K.
    pub progress_c: f32,
    /// How much a watch's error may grow before it is a reversed TEC, K.
    pub wrong_sign_c: f32,
    /// |drive| from which a TEC current is expected.
    pub open_drive: f32,
    /// |I| below which the TEC counts as disconnected, A.
    pub open_current_a: f32,
    /// Heating current limit, A.
    pub max_heat_a: f32,
    /// Cooling current limit, A.
    pub max_cool_a: f32,
    /// TEC voltage limit, V.
    pub max_tec_v: f32,
    /// Lowest supply voltage, V.
    pub min_supply_v: f32,
    /// Soft start: time from zero to full drive, s.
    pub soft_start_s: f32,
    /// Fastest change of the loop's setpoint after a new one is asked for, K/s (infinite: a
    /// step).
    pub setpoint_slew_c_per_s: f32,
    /// "Temperature stable": within this distance of the setpoint, K …
    pub stable_band_c: f32,
    /// … for this long, s.
    pub stable_s: f32,
}

impl Default for Limits {
    /// −10..50 °C (a common operating-case range of TO-can laser diodes: set it from your
    /// diode's datasheet); open above 300 kΩ, short below 250 Ω, 5 samples; runaway watch
    /// beyond 1 °C under ≥ 95 % drive, 0.5 °C of progress in 20 s, reversed at 0.5 °C the
    /// wrong way; TEC open at ≥ 20 % drive and < 0.05 A; the TEC1-12706's maxima (6 A both
    /// ways, 15.4 V); supply ≥ 4 V (of 5); soft start 2 s; no setpoint slew limit (a new
    /// setpoint is a step); stable within 0.03 °C for 5 s.
    fn default() -> Self {
        Self {
            min_c: -10.0,
            max_c: 50.0,
            open_ohm: 300e3,
            short_ohm: 250.0,
            samples: 5,
            watch_band_c: 1.0,
            watch_drive: 0.95,
            watch_period_s: 20.0,
            progress_c: 0.5,
            wrong_sign_c: 0.5,
            open_drive: 0.2,
            open_current_a: 0.05,
            max_heat_a: 6.0,
            max_cool_a: 6.0,
            max_tec_v: 15.4,
            min_supply_v: 4.0,
            soft_start_s: 2.0,
            setpoint_slew_c_per_s: f32::INFINITY,
            stable_band_c: 0.03,
            stable_s: 5.0,
        }
    }
}

/// A parameter of the protections or the channels out of range: its name and value.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Invalid {
    /// The parameter.
    pub name: &'static str,
    /// Its value.
    pub value: f32,
}

impl core::fmt::Display for Invalid {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        write!(
            f,
            "protection parameter `{}` = {} is out of range",
            self.name, self.value
        )
    }
}

impl Limits {
    /// Every value finite; `min_c < max_c`; `short_ohm < open_ohm`; the times, bands,
    /// currents and voltages > 0; the drives in (0, 1]; `samples ≥ 1`.
    pub fn validate(&self) -> Result<(), Invalid> {
        let bad = |name, value| Err(Invalid { name, value });
        let positive = [
            ("short_ohm", self.short_ohm),
            ("watch_band_c", self.watch_band_c),
            ("watch_period_s", self.watch_period_s),
            ("progress_c", self.progress_c),
            ("wrong_sign_c", self.wrong_sign_c),
            ("open_current_a", self.open_current_a),
            ("max_heat_a", self.max_heat_a),
            ("max_cool_a", self.max_cool_a),
            ("max_tec_v", self.max_tec_v),
            ("min_supply_v", self.min_supply_v),
            ("soft_start_s", self.soft_start_s),
            ("stable_band_c", self.stable_band_c),
            ("stable_s", self.stable_s),
        ];
        for (name, v) in positive {
            if !(v.is_finite() && v > 0.0) {
                return bad(name, v);
            }
        }
        if self.setpoint_slew_c_per_s.is_nan() || self.setpoint_slew_c_per_s <= 0.0 {
            return bad("setpoint_slew_c_per_s", self.setpoint_slew_c_per_s);
        }
        for (name, v) in [
            ("watch_drive", self.watch_drive),
            ("open_drive", self.open_drive),
        ] {
            if !(v > 0.0 && v <= 1.0) {
                return bad(name, v);
            }
        }
        if !(self.min_c.is_finite() && self.max_c.is_finite() && self.min_c < self.max_c) {
            return bad("max_c", self.max_c);
        }
        if !(self.open_ohm.is_finite() && self.open_ohm > self.short_ohm) {
            return bad("open_ohm", self.open_ohm);
        }
        if self.samples == 0 {
            return bad("samples", 0.0);
        }
        Ok(())
    }
}

/// Why the drive is off, latched until cleared. The code is what the status record carries.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "std", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "std", serde(rename_all = "kebab-case"))]
#[repr(u8)]
pub enum Fault {
    /// The thermistor reads open (its resistance above `open_ohm`).
    ThermistorOpen = 1,
    /// The thermistor reads shorted.
    ThermistorShort = 2,
    /// The diode is hotter than `max_c`.
    OverTemperature = 3,
    /// The diode is colder than `min_c`.
    UnderTemperature = 4,
    /// Saturated drive does not bring the temperature toward the setpoint.
    ThermalRunaway = 5,
    /// Saturated drive moves the temperature away from the setpoint (a reversed TEC).
    WrongSign = 6,
    /// Drive but no TEC current (a disconnected module).
    TecOpen = 7,
    /// The TEC current above 1.25 × its limit (a short in the module or its wiring).
    OverCurrent = 8,
    /// The supply below `min_supply_v`.
    SupplyLow = 9,
}

impl Fault {
    /// The fault's code (1-9; 0 is "no fault" in the status record).
    pub fn code(self) -> u8 {
        self as u8
    }
}

/// What the protections read each step (averaged ADC codes of their channels).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Inputs {
    /// The thermistor's divider node `U_r·R_t/(R_t + R3)` through the channel's divider.
    pub thermistor_code: f32,
    /// The TEC current through the shunt amplifier, around mid-scale (positive cools).
    pub current_code: f32,
    /// The supply through its divider.
    pub supply_code: f32,
}

/// How the protection channels' codes turn into physical values (the board's nominal parts).
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "std", derive(serde::Serialize, serde::Deserialize))]
pub struct Channels {
    /// Bridge excitation `U_r`, V.
    pub u_ref_v: f32,
    /// R3, in series with the thermistor, Ω.
    pub r3_ohm: f32,
    /// The thermistor's β, K.
    pub beta_k: f32,
    /// Its resistance at `t0_c`, Ω.
    pub r0_ohm: f32,
    /// Its reference temperature, °C.
    pub t0_c: f32,
    /// Divider node volts per thermistor-channel code.
    pub node_v_per_code: f32,
    /// Current channel: the code of zero current.
    pub current_mid_code: f32,
    /// Amperes per current-channel code.
    pub amps_per_code: f32,
    /// Supply volts per supply-channel code.
    pub supply_v_per_code: f32,
}

/// The protection channels' values in physical units.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Readings {
    /// The thermistor's divider node, V.
    pub node_v: f32,
    /// TEC current, A (positive cools).
    pub current_a: f32,
    /// Supply, V.
    pub supply_v: f32,
}

impl Channels {
    /// The physical values of one step's codes (multiplications only).
    #[inline]
    pub fn convert(&self, x: &Inputs) -> Readings {
        Readings {
            node_v: x.thermistor_code * self.node_v_per_code,
            current_a: (x.current_code - self.current_mid_code) * self.amps_per_code,
            supply_v: x.supply_code * self.supply_v_per_code,
        }
    }

    /// The thermistor's resistance at a node voltage, Ω (infinite at or above `U_r`, 0 at or
    /// below zero).
    pub fn resistance(&self, node_v: f32) -> f32 {
        if node_v >= self.u_ref_v {
            f32::INFINITY
        } else if node_v <= 0.0 {
            0.0
        } else {
            self.r3_ohm * node_v / (self.u_ref_v - node_v)
        }
    }

    /// The thermistor's temperature at a node voltage by the β equation, °C (NaN for an
    /// open or shorted node).
    pub fn temperature(&self, node_v: f32) -> f32 {
        let r = self.resistance(node_v);
        if !(r > 0.0 && r.is_finite()) {
            return f32::NAN;
        }
        1.0 / (1.0 / (self.t0_c + 273.15) + ln(r / self.r0_ohm) / self.beta_k) - 273.15
    }

    /// The node voltage of a resistance.
    fn node_of(&self, r_ohm: f32) -> f32 {
        self.u_ref_v * r_ohm / (r_ohm + self.r3_ohm)
    }

    /// The node voltage at which the thermistor reads `t_c` (bisection on
    /// [`Channels::temperature`], which falls as the node rises).
    fn node_at(&self, t_c: f32) -> f32 {
        let (mut lo, mut hi) = (0.0f32, self.u_ref_v);
        for _ in 0..40 {
            let mid = 0.5 * (lo + hi);
            if self.temperature(mid) > t_c {
                lo = mid;
            } else {
                hi = mid;
            }
        }
        0.5 * (lo + hi)
    }
}

/// A duration in whole steps of `period_s` (at least 1).
fn steps(s: f32, period_s: f32) -> u32 {
    let n = s / period_s + 0.5;
    if n >= u32::MAX as f32 {
        u32::MAX
    } else {
        (n as u32).max(1)
    }
}

/// What the checks compare with, derived once from the limits and the channels: the
/// node-voltage bands (an NTC: the node falls as the temperature rises) and the durations in
/// steps.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Bands {
    /// Above: open.
    open_v: f32,
    /// Below: shorted.
    short_v: f32,
    /// Below: hotter than `max_c`.
    hot_v: f32,
    /// Above: colder than `min_c`.
    cold_v: f32,
    /// `watch_period_s`, `soft_start_s` and `stable_s` in steps.
    watch_steps: u32,
    soft_steps: u32,
    stable_steps: u32,
}

/// Natural logarithm in `f32` without `std` (`x = m·2^e`, `m` in [√½, √2), then
/// `ln m = 2·atanh((m − 1)/(m + 1))` by its series to s⁹): relative error below 1e-6 on
/// positive normal numbers; NaN for x ≤ 0.
pub fn ln(x: f32) -> f32 {
    if x == f32::INFINITY {
        return x;
    }
    if x.is_nan() || x <= 0.0 {
        return f32::NAN;
    }
    let bits = x.to_bits();
    let mut e = ((bits >> 23) & 0xff) as i32 - 127;
    let mut m = f32::from_bits((bits & 0x007f_ffff) | 0x3f80_0000);
    if e == -127 {
        // subnormal: scale up first
        return ln(x * 8_388_608.0) - 23.0 * core::f32::consts::LN_2;
    }
    if m > core::f32::consts::SQRT_2 {
        m *= 0.5;
        e += 1;
    }
    let s = (m - 1.0) / (m + 1.0);
    let s2 = s * s;
    let series = s * (2.0 + s2 * (2.0 / 3.0 + s2 * (0.4 + s2 * (2.0 / 7.0 + s2 * (2.0 / 9.0)))));
    series + e as f32 * core::f32::consts::LN_2
}

/// `e^x` in `f32` without `std` (`x = k·ln 2 + r`, |r| ≤ ln 2 / 2, then `e^r` by its series
/// to r⁷ and `2^k` from the exponent bits): relative error below 1e-6 where the result is a
/// normal number; 0 below, infinity above, NaN for NaN.
pub fn exp(x: f32) -> f32 {
    if x.is_nan() {
        return x;
    }
    if x > 88.7 {
        return f32::INFINITY;
    }
    if x < -87.3 {
        return 0.0;
    }
    let kf = x * core::f32::consts::LOG2_E;
    let k = (if kf < 0.0 { kf - 0.5 } else { kf + 0.5 }) as i32;
    // r = x − k·ln 2 in two parts, so that r keeps its low bits
    let r = (x - k as f32 * 0.693_145_75) - k as f32 * 1.428_606_8e-6;
    let p = 1.0
        + r * (1.0
            + r * (0.5
                + r * (1.0 / 6.0
                    + r * (1.0 / 24.0 + r * (1.0 / 120.0 + r * (1.0 / 720.0 + r / 5040.0))))));
    p * f32::from_bits(((k + 127) as u32) << 23)
}

/// A runaway watch: saturated drive toward the setpoint, since step `since`, from error `e0`.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Watch {
    since: u32,
    e0: f32,
}

/// The protections' state (one per loop).
#[derive(Debug, Clone, PartialEq)]
pub struct Protection {
    limits: Limits,
    channels: Channels,
    bands: Bands,
    period_s: f32,
    fault: Option<Fault>,
    /// Consecutive steps each sample-counted condition has held.
    counts: [u16; 7],
    /// Whether any of `counts` is non-zero.
    counting: bool,
    /// Time since start or the last clear, s.
    /// Steps since start or the last clear, saturating (the soft start).
    running: u32,
    /// Steps, wrapping (the watch's clock: differences stay right across the wrap).
    clock: u32,
    watch: Option<Watch>,
    /// The current limit's scale of the drive (1 = unlimited).
    current_scale: f32,
    stable_for: u32,
}

impl Protection {
    /// Protections with `limits` on the board's `channels` for a loop stepping every
    /// `period_s` seconds.
    pub fn new(limits: Limits, channels: Channels, period_s: f32) -> Result<Self, Invalid> {
        limits.validate()?;
        if !(period_s.is_finite() && period_s > 0.0) {
            return Err(Invalid {
                name: "period_s",
                value: period_s,
            });
        }
        let c = &channels;
        for (name, v) in [
            ("u_ref_v", c.u_ref_v),
            ("r3_ohm", c.r3_ohm),
            ("beta_k", c.beta_k),
            ("r0_ohm", c.r0_ohm),
            ("node_v_per_code", c.node_v_per_code),
            ("amps_per_code", c.amps_per_code),
            ("supply_v_per_code", c.supply_v_per_code),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Err(Invalid { name, value: v });
            }
        }
        let bands = Bands {
            open_v: c.node_of(limits.open_ohm),
            short_v: c.node_of(limits.short_ohm),
            hot_v: c.node_at(limits.max_c),
            cold_v: c.node_at(limits.min_c),
            watch_steps: steps(limits.watch_period_s, period_s),
            soft_steps: steps(limits.soft_start_s, period_s),
            stable_steps: steps(limits.stable_s, period_s),
        };
        Ok(Self {
            limits,
            channels,
            bands,
            period_s,
            fault: None,
            counts: [0; 7],
            counting: false,
            running: 0,
            clock: 0,
            watch: None,
            current_scale: 1.0,
            stable_for: 0,
        })
    }

    /// The parameters.
    pub fn limits(&self) -> &Limits {
        &self.limits
    }

    /// The channels' conversion.
    pub fn channels(&self) -> &Channels {
        &self.channels
    }

    /// The control period, s.
    pub fn period_s(&self) -> f32 {
        self.period_s
    }

    /// Replaces the limits at run time (a command), checked as [`Protection::new`] checks
    /// them; the state (a latched fault, the watch, the counts) is kept.
    pub fn set_limits(&mut self, limits: Limits) -> Result<(), Invalid> {
        let p = Protection::new(limits, self.channels, self.period_s)?;
        (self.limits, self.bands) = (p.limits, p.bands);
        Ok(())
    }

    /// The latched fault, if any.
    pub fn fault(&self) -> Option<Fault> {
        self.fault
    }

    /// Whether the temperature has been within the stable band for the stable time.
    pub fn stable(&self) -> bool {
        self.fault.is_none() && self.stable_for >= self.bands.stable_steps
    }

    /// Clears a latched fault (a command): the soft start and the watches start over.
    pub fn clear(&mut self) {
        self.fault = None;
        self.counts = [0; 7];
        self.counting = false;
        self.running = 0;
        self.watch = None;
        self.current_scale = 1.0;
        self.stable_for = 0;
    }

    /// Runs every check on this step's readings, with the setpoint, the loop's own
    /// temperature estimate (the error channel: what "stable" is judged on) and the drive
    /// applied since the last step (in [−1, 1], positive heats); returns the latched fault.
    /// The thermistor and temperature checks compare the node voltage with bands computed
    /// once; the absolute temperature is computed only under saturated drive (the watch).
    #[inline]
    pub fn check(
        &mut self,
        r: &Readings,
        setpoint_c: f32,
        estimate_c: f32,
        drive: f32,
    ) -> Option<Fault> {
        if self.fault.is_some() {
            return self.fault;
        }
        let (l, b) = (&self.limits, &self.bands);
        // the temperature checks only on a thermistor in its range (an open or shorted one
        // reads anything, and trips its own check)
        let valid = r.node_v >= b.short_v && r.node_v <= b.open_v;
        let limit_a = if drive > 0.0 {
            l.max_heat_a
        } else {
            l.max_cool_a
        };
        let conditions = [
            r.node_v > b.open_v,
            r.node_v < b.short_v,
            valid && r.node_v < b.hot_v,
            valid && r.node_v > b.cold_v,
            abs(drive) >= l.open_drive && abs(r.current_a) < l.open_current_a,
            abs(r.current_a) > 1.25 * limit_a,
            r.supply_v < l.min_supply_v,
        ];
        let faults = [
            Fault::ThermistorOpen,
            Fault::ThermistorShort,
            Fault::OverTemperature,
            Fault::UnderTemperature,
            Fault::TecOpen,
            Fault::OverCurrent,
            Fault::SupplyLow,
        ];
        // the usual step: no condition now and none counting
        if self.counting || conditions.iter().any(|&c| c) {
            self.counting = false;
            for (i, &c) in conditions.iter().enumerate() {
                self.counts[i] = if c {
                    self.counts[i].saturating_add(1)
                } else {
                    0
                };
                self.counting |= c;
                // the sensor checks first: a shorted thermistor also reads "too hot"
                if self.counts[i] >= l.samples {
                    let f = faults[i];
                    return self.trip(f);
                }
            }
        }
        // time in whole steps (an f32 sum of periods stops growing after a few days)
        self.running = self.running.saturating_add(1);
        self.clock = self.clock.wrapping_add(1);
        // the watch: saturated drive that should reduce the error (heating when cold)
        let watched = valid && abs(drive) >= l.watch_drive && {
            let e = self.channels.temperature(r.node_v) - setpoint_c;
            let toward = (e < 0.0) == (drive > 0.0);
            if toward && abs(e) > l.watch_band_c {
                match self.watch {
                    None => {
                        self.watch = Some(Watch {
                            since: self.clock,
                            e0: abs(e),
                        })
                    }
                    Some(w) => {
                        if abs(e) > w.e0 + l.wrong_sign_c {
                            return self.trip(Fault::WrongSign);
                        }
                        if abs(e) <= w.e0 - l.progress_c {
                            // progress made: watch the next stretch
                            self.watch = Some(Watch {
                                since: self.clock,
                                e0: abs(e),
                            });
                        } else if self.clock.wrapping_sub(w.since) >= b.watch_steps {
                            return self.trip(Fault::ThermalRunaway);
                        }
                    }
                }
                true
            } else {
                false
            }
        };
        if !watched {
            self.watch = None;
        }
        if valid && abs(estimate_c - setpoint_c) <= l.stable_band_c {
            self.stable_for = self.stable_for.saturating_add(1);
        } else {
            self.stable_for = 0;
        }
        None
    }

    fn trip(&mut self, f: Fault) -> Option<Fault> {
        self.fault = Some(f);
        self.watch = None;
        self.stable_for = 0;
        self.fault
    }

    /// The drive allowed this step for the controller's `u` (in [−1, 1]): zero under a
    /// fault; else bounded by the soft start, the voltage limit at the measured supply and
    /// the direction's current limit (scaled by `limit / |I|` while the measured current,
    /// from the last step's drive, exceeds it; recovering by 1 % a step).
    #[inline]
    pub fn limit(&mut self, u: f32, r: &Readings) -> f32 {
        if self.fault.is_some() {
            return 0.0;
        }
        let l = &self.limits;
        let (limit_a, same_way) = if u > 0.0 {
            (l.max_heat_a, r.current_a < 0.0)
        } else {
            (l.max_cool_a, r.current_a > 0.0)
        };
        if same_way && abs(r.current_a) > limit_a {
            self.current_scale = (self.current_scale * limit_a / abs(r.current_a)).max(0.0);
        } else {
            self.current_scale = (self.current_scale + 0.01).min(1.0);
        }
        // (divisions only while they bind)
        let ramp = self.bands.soft_steps;
        let soft = if self.running < ramp {
            self.running as f32 / ramp as f32
        } else {
            1.0
        };
        let volts = if r.supply_v > l.max_tec_v {
            l.max_tec_v / r.supply_v
        } else if r.supply_v > 0.0 {
            1.0
        } else {
            0.0
        };
        let cap = soft.min(volts).min(self.current_scale);
        u.clamp(-cap, cap)
    }
}

fn abs(x: f32) -> f32 {
    if x < 0.0 { -x } else { x }
}

/// The default board's channels (`components::Monitor` on the paper's bridge, a 10 kΩ β =
/// 3950 K thermistor, a 12-bit 3.3 V ADC), written out for the tests.
#[cfg(test)]
pub(crate) fn board_channels() -> Channels {
    Channels {
        u_ref_v: 5.0,
        r3_ohm: 4900.0,
        beta_k: 3950.0,
        r0_ohm: 10e3,
        t0_c: 25.0,
        node_v_per_code: 2.0 * 3.3 / 4096.0,
        current_mid_code: 2048.0,
        amps_per_code: 3.3 / 4096.0 / 0.4,
        supply_v_per_code: 2.0 * 3.3 / 4096.0,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn exp_matches_the_library() {
        let mut worst = 0f64;
        let mut x = -87.0f32;
        while x < 88.0 {
            let want = f64::from(x).exp();
            worst = worst.max(((f64::from(exp(x)) - want) / want).abs());
            x += 0.0137;
        }
        assert!(worst < 1e-6, "{worst}");
        assert_eq!(exp(0.0), 1.0);
        assert_eq!(exp(100.0), f32::INFINITY);
        assert_eq!(exp(-100.0), 0.0);
        assert!(exp(f32::NAN).is_nan());
        // ln and exp invert each other
        for v in [0.37f32, 1.0, 250.0, 10e3, 300e3] {
            assert!((exp(ln(v)) / v - 1.0).abs() < 1e-5, "{v}");
        }
    }

    #[test]
    fn ln_matches_the_library() {
        let mut worst = 0f64;
        let mut x = 1e-30f32;
        while x < 1e30 {
            let rel =
                ((f64::from(ln(x)) - f64::from(x).ln()) / f64::from(x).ln().abs().max(1.0)).abs();
            worst = worst.max(rel);
            x *= 1.0173;
        }
        assert!(worst < 1e-6, "{worst}");
        assert!(ln(0.0).is_nan() && ln(-1.0).is_nan() && ln(f32::NAN).is_nan());
        assert_eq!(ln(f32::INFINITY), f32::INFINITY);
        assert!((ln(1e-40) - 1e-40f64.ln() as f32).abs() < 1e-4, "subnormal");
    }

    /// The node voltage of the default β thermistor at `t_c` (f64, independently of the code
    /// under test).
    fn node_at(t_c: f64) -> f32 {
        let r = 10e3 * (3950.0 * (1.0 / (t_c + 273.15) - 1.0 / 298.15)).exp();
        (5.0 * r / (r + 4900.0)) as f32
    }

    fn readings(diode_c: f64, current_a: f32) -> Readings {
        Readings {
            node_v: node_at(diode_c),
            current_a,
            supply_v: 5.0,
        }
    }

    fn protection(l: Limits) -> Protection {
        Protection::new(l, board_channels(), 0.01).unwrap()
    }

    #[test]
    fn the_channels_give_the_thermistors_temperature() {
        let c = board_channels();
        let r = c.convert(&Inputs {
            thermistor_code: node_at(25.0) / c.node_v_per_code,
            current_code: 2048.0 + 1.0 / c.amps_per_code,
            supply_code: 5.0 / c.supply_v_per_code,
        });
        assert!((c.temperature(r.node_v) - 25.0).abs() < 1e-3, "{r:?}");
        assert!((r.current_a - 1.0).abs() < 1e-5 && (r.supply_v - 5.0).abs() < 1e-5);
        for t in [-30.0, -10.0, 0.0, 20.0, 50.0, 100.0] {
            let got = c.temperature(node_at(t));
            assert!((f64::from(got) - t).abs() < 5e-3, "{t}: {got}");
            // the bands' bisection inverts it
            assert!((c.node_at(t as f32) - node_at(t)).abs() < 1e-5, "{t}");
        }
        // open: the node at the excitation; short: at zero
        assert!(c.resistance(5.0).is_infinite() && c.temperature(5.0).is_nan());
        assert!(c.resistance(0.0) == 0.0 && c.temperature(0.0).is_nan());
    }

    #[test]
    fn each_condition_trips_after_its_samples_and_latches() {
        let l = Limits::default();
        let open = Readings {
            node_v: 5.0,
            ..readings(20.0, 0.5)
        };
        let short = Readings {
            node_v: 0.001,
            ..readings(20.0, 0.5)
        };
        let low = Readings {
            supply_v: 3.0,
            ..readings(20.0, 0.5)
        };
        let cases: [(Readings, f32, Fault); 7] = [
            (open, 0.5, Fault::ThermistorOpen),
            (short, 0.5, Fault::ThermistorShort),
            (readings(51.0, -0.5), -0.5, Fault::OverTemperature),
            (readings(-11.0, 0.5), 0.5, Fault::UnderTemperature),
            (readings(20.0, 0.0), 0.5, Fault::TecOpen),
            (readings(20.0, 8.0), -0.5, Fault::OverCurrent),
            (low, -0.5, Fault::SupplyLow),
        ];
        for (r, drive, want) in cases {
            let mut p = protection(l);
            for _ in 1..l.samples {
                assert_eq!(p.check(&r, 20.0, 20.0, drive), None, "{want:?} early");
            }
            assert_eq!(p.check(&r, 20.0, 20.0, drive), Some(want));
            // latched: good readings do not clear it, the drive stays off
            assert_eq!(p.check(&readings(20.0, 0.5), 20.0, 20.0, 0.1), Some(want));
            assert_eq!(p.limit(1.0, &readings(20.0, 0.5)), 0.0);
            assert!(!p.stable());
            p.clear();
            assert_eq!(p.check(&readings(20.0, 0.5), 20.0, 20.0, 0.1), None);
        }
        // inside the limits (49.9 and −9.9 °C) nothing trips; one bad sample among good
        // ones never does
        let mut p = protection(l);
        for k in 0..100 {
            let t = match k % l.samples as usize {
                0 => 60.0,
                1 => 49.9,
                _ => -9.9,
            };
            assert_eq!(p.check(&readings(t, 0.5), 20.0, 20.0, 0.1), None, "{k}");
        }
    }

    /// Heating at full drive from 5 K below without progress trips a runaway after the
    /// watch period and not before (`each` runs after every step that did not trip).
    fn runaway_after_the_period(p: &mut Protection, mut each: impl FnMut(&mut Protection)) {
        let steps = (p.limits.watch_period_s / 0.01) as usize;
        for k in 0..steps + 10 {
            if let Some(f) = p.check(&readings(15.0, -2.0), 20.0, 15.0, 1.0) {
                assert!(k + 1 >= steps - 1, "tripped early at {k}");
                assert_eq!(f, Fault::ThermalRunaway);
                return;
            }
            each(p);
        }
        panic!("no runaway after {} steps", steps + 10);
    }

    #[test]
    fn the_watch_tells_runaway_from_a_reversed_tec() {
        let l = Limits::default();
        let steps = (l.watch_period_s / 0.01) as usize;
        // heating at full drive from 5 K below: no progress → runaway after the period
        runaway_after_the_period(&mut protection(l), |_| {});
        // enough progress every period: never trips
        let mut p = protection(l);
        for k in 0..10 * steps {
            let t = 10.0 + 0.6 * (k as f64 * 0.01 / f64::from(l.watch_period_s));
            if t > 18.5 {
                break;
            }
            assert_eq!(
                p.check(&readings(t, -2.0), 20.0, t as f32, 1.0),
                None,
                "{k}"
            );
        }
        // moving away under drive: wrong sign
        let mut p = protection(l);
        let mut got = None;
        for k in 0..steps {
            let t = 15.0 - 0.01 * k as f64;
            got = got.or(p.check(&readings(t, -2.0), 20.0, t as f32, 1.0));
        }
        assert_eq!(got, Some(Fault::WrongSign));
        // cooling at full drive when cold is not "toward"; unsaturated drive is not watched
        for drive in [-1.0, 0.5] {
            let mut p = protection(l);
            for _ in 0..2 * steps {
                assert_eq!(p.check(&readings(15.0, 2.0), 20.0, 15.0, drive), None);
            }
        }
    }

    #[test]
    fn the_watch_keeps_time_after_months_of_running() {
        // the watch's clock wraps (497 days at 100 Hz): a runaway across the wrap still trips
        // after its period, and the soft start stays done
        let l = Limits::default();
        let mut p = protection(l);
        p.clock = u32::MAX - 100;
        p.running = u32::MAX;
        runaway_after_the_period(&mut p, |p| {
            assert_eq!(
                p.limit(1.0, &readings(15.0, -2.0)),
                1.0,
                "soft start came back"
            );
        });
    }

    #[test]
    fn stable_after_its_time_in_the_band() {
        let l = Limits::default();
        let mut p = protection(l);
        let steps = (l.stable_s / 0.01) as usize;
        for _ in 0..steps - 1 {
            p.check(&readings(20.0, 0.5), 20.0, 20.02, 0.1);
        }
        assert!(!p.stable());
        p.check(&readings(20.0, 0.5), 20.0, 20.02, 0.1);
        assert!(p.stable());
        p.check(&readings(20.0, 0.5), 20.0, 20.05, 0.1);
        assert!(!p.stable(), "out of the band: the time starts over");
    }

    #[test]
    fn the_drive_is_bounded_by_soft_start_voltage_and_current() {
        let l = Limits::default();
        let mut p = protection(l);
        // soft start: after 0.5 s, a quarter of the drive
        for _ in 0..50 {
            p.check(&readings(20.0, 0.5), 20.0, 20.0, 0.0);
        }
        assert!((p.limit(1.0, &readings(20.0, 0.5)) - 0.25).abs() < 1e-3);
        for _ in 0..200 {
            p.check(&readings(20.0, 0.5), 20.0, 20.0, 0.0);
        }
        assert_eq!(p.limit(-1.0, &readings(20.0, 0.5)), -1.0);
        // a 24 V supply: at most 15.4/24 of the drive
        let high = Readings {
            supply_v: 24.0,
            ..readings(20.0, 0.5)
        };
        assert!((p.limit(1.0, &high) - 15.4 / 24.0).abs() < 1e-6);
        // cooling at 9 A against a 6 A limit: scaled by 6/9 (heating is another limit)
        let hot = readings(20.0, 9.0);
        assert!((p.limit(-1.0, &hot) + 6.0 / 9.0).abs() < 1e-6);
        let mut q = protection(Limits {
            max_heat_a: 2.0,
            ..l
        });
        for _ in 0..300 {
            q.check(&readings(20.0, 0.0), 20.0, 20.0, 0.0);
        }
        assert!((q.limit(1.0, &readings(20.0, -3.0)) - 2.0 / 3.0).abs() < 1e-6);
    }

    #[test]
    fn bad_limits_and_channels_are_named() {
        let l = Limits::default();
        let name = |l: Limits| Protection::new(l, board_channels(), 0.01).unwrap_err().name;
        assert_eq!(name(Limits { max_c: -20.0, ..l }), "max_c");
        assert_eq!(name(Limits { samples: 0, ..l }), "samples");
        let slew = Limits {
            setpoint_slew_c_per_s: 0.0,
            ..l
        };
        assert_eq!(name(slew), "setpoint_slew_c_per_s");
        assert_eq!(
            name(Limits {
                watch_drive: 1.5,
                ..l
            }),
            "watch_drive"
        );
        assert_eq!(
            name(Limits {
                open_ohm: 100.0,
                ..l
            }),
            "open_ohm"
        );
        let nan = Limits {
            soft_start_s: f32::NAN,
            ..l
        };
        assert_eq!(name(nan), "soft_start_s");
        assert_eq!(
            Protection::new(l, board_channels(), 0.0).unwrap_err().name,
            "period_s"
        );
        let c = Channels {
            beta_k: -1.0,
            ..board_channels()
        };
        assert_eq!(Protection::new(l, c, 0.01).unwrap_err().name, "beta_k");
    }
}
