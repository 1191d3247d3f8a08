//! The bridge on real pins (feature `hal`): embedded-hal 1.0's [`SetDutyCycle`] for the PWM
//! that gates the bridge (the drivers' enable, say) and four [`OutputPin`]s for the switches
//! K1-K4. `no_std`, like the firmware.
//!
//! [`Outputs::apply`] takes one control step's [`Command`]: the direction goes through the
//! dead-time logic ([`HBridge`], its dead time counted in calls) onto the pins, the pins that
//! open are set before the duty and the pins that close after it, and a reversal passes
//! through a call with every switch open and the duty at zero. [`Outputs::release`] is the
//! safe state a fault calls for.
use embedded_hal::digital::OutputPin;
use embedded_hal::pwm::SetDutyCycle;

use crate::firmware::{Command, HBridge, Switches};

/// Why an output could not be set: the PWM's error or a pin's.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum OutputError<P, K> {
    /// Setting the duty failed.
    Pwm(P),
    /// Setting a switch's pin failed.
    Pin(K),
}

/// The PWM and the switch pins of one H-bridge.
#[derive(Debug)]
pub struct Outputs<P, K> {
    pwm: P,
    switches: [K; 4],
    bridge: HBridge,
    period: u16,
}

impl<P: SetDutyCycle, K: OutputPin> Outputs<P, K> {
    /// The outputs of a bridge whose PWM timer counts `period` per period (the firmware's
    /// `PwmTimer::period`, at least 1), with `dead_steps` calls of [`Outputs::apply`] of dead
    /// time at a reversal (at least 1: one control period is far longer than any switch's
    /// turn-off time). `switches` are K1-K4 in [`Switches`]' order.
    pub fn new(pwm: P, switches: [K; 4], period: u16, dead_steps: u16) -> Self {
        Self {
            pwm,
            switches,
            bridge: HBridge::new(dead_steps.max(1)),
            period: period.max(1),
        }
    }

    /// Applies one control step's command; returns the switch states set. The compare goes
    /// out as `compare / period` of the PWM's maximum duty (the per-period dither `extra`
    /// needs the timer's own interrupt and is not applied here).
    pub fn apply(&mut self, cmd: &Command) -> Result<Switches, OutputError<P::Error, K::Error>> {
        let s = self.bridge.tick(cmd.direction, true);
        // open first, so that no two switches of a leg are ever commanded closed together
        for (k, _) in self.switches.iter_mut().zip(s).filter(|(_, on)| !on) {
            k.set_low().map_err(OutputError::Pin)?;
        }
        let compare = if s.iter().any(|&on| on) {
            cmd.compare.min(self.period)
        } else {
            0
        };
        self.pwm
            .set_duty_cycle_fraction(compare, self.period)
            .map_err(OutputError::Pwm)?;
        for (k, _) in self.switches.iter_mut().zip(s).filter(|(_, on)| *on) {
            k.set_high().map_err(OutputError::Pin)?;
        }
        Ok(s)
    }

    /// The safe state: the duty at zero, then every switch open; the next [`Outputs::apply`]
    /// starts from rest.
    pub fn release(&mut self) -> Result<(), OutputError<P::Error, K::Error>> {
        self.pwm
            .set_duty_cycle_fully_off()
            .map_err(OutputError::Pwm)?;
        for k in &mut self.switches {
            k.set_low().map_err(OutputError::Pin)?;
        }
        self.bridge = HBridge::new(self.bridge.dead_ticks());
        Ok(())
    }

    /// The PWM and the pins back.
    pub fn free(self) -> (P, [K; 4]) {
        (self.pwm, self.switches)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::firmware::Direction;
    use embedded_hal_mock::eh1::digital::{Mock as Pin, State, Transaction as PinT};
    use embedded_hal_mock::eh1::pwm::{Mock as Pwm, Transaction as PwmT};

    fn cmd(direction: Direction, compare: u16) -> Command {
        Command {
            compare,
            extra: 0,
            direction,
        }
    }

    /// The pins' expected states over the calls, per switch.
    fn pins(states: &[Switches]) -> [Pin; 4] {
        core::array::from_fn(|i| {
            let t: Vec<PinT> = states
                .iter()
                .map(|s| PinT::set(if s[i] { State::High } else { State::Low }))
                .collect();
            Pin::new(&t)
        })
    }

    #[test]
    fn a_reversal_opens_every_switch_before_closing_the_other_pair() {
        let (cool, open, heat) = (
            [true, true, false, false],
            [false; 4],
            [false, false, true, true],
        );
        // cool at 100/400, reverse (one call of dead time), heat at 200/400, release
        let max = 1000;
        let mut duty = Vec::new();
        for d in [250, 0, 500] {
            duty.extend([PwmT::max_duty_cycle(max), PwmT::set_duty_cycle(d)]);
        }
        duty.push(PwmT::set_duty_cycle(0));
        // each call's pin writes, then release's four lows
        let k = pins(&[cool, open, heat, open]);
        let mut out = Outputs::new(Pwm::new(&duty), k, 400, 1);
        assert_eq!(out.apply(&cmd(Direction::Cool, 100)).unwrap(), cool);
        assert_eq!(out.apply(&cmd(Direction::Heat, 200)).unwrap(), open);
        assert_eq!(out.apply(&cmd(Direction::Heat, 200)).unwrap(), heat);
        out.release().unwrap();
        let (mut pwm, ks) = out.free();
        pwm.done();
        for mut p in ks {
            p.done();
        }
    }

    #[test]
    fn a_fault_opens_the_bridge_and_a_pin_error_is_returned() {
        use embedded_hal_mock::eh1::MockError;
        let cool = [true, true, false, false];
        let duty = [
            PwmT::max_duty_cycle(400),
            PwmT::set_duty_cycle(300),
            PwmT::max_duty_cycle(400),
            PwmT::set_duty_cycle(0),
        ];
        // a fault's command is `Off` with compare 0: every switch open, the duty 0
        let k = pins(&[cool, [false; 4]]);
        let mut out = Outputs::new(Pwm::new(&duty), k, 400, 1);
        out.apply(&cmd(Direction::Cool, 300)).unwrap();
        assert_eq!(out.apply(&cmd(Direction::Off, 0)).unwrap(), [false; 4]);
        let (mut pwm, ks) = out.free();
        pwm.done();
        for mut p in ks {
            p.done();
        }
        // K1 refuses: the error comes back as a pin error, before the duty is touched
        let err = MockError::Io(std::io::ErrorKind::NotConnected);
        let k = [
            Pin::new(&[PinT::set(State::Low).with_error(err.clone())]),
            Pin::new(&[]),
            Pin::new(&[]),
            Pin::new(&[]),
        ];
        let mut out = Outputs::new(Pwm::new(&[]), k, 400, 1);
        assert_eq!(
            out.apply(&cmd(Direction::Off, 0)),
            Err(OutputError::Pin(err))
        );
        // the duty and the other pins were not reached
        let (mut pwm, ks) = out.free();
        pwm.done();
        for mut p in ks {
            p.done();
        }
    }
}
