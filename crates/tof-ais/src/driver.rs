//! Illumination drivers: the trait the loop talks to, the simulated driver, and a real one
//! over the `embedded-hal` 1.0 `I2c` trait.
//!
//! Register map (OPT8241 CDK, TI Voxel SDK parameter `illum_power` = `0x5401[7:0]`): read here
//! as 7-bit device address `0x54`, register `0x01`, an 8-bit digital-potentiometer code. Power
//! fraction `p = 0.48 + code·0.52/255` (the SDK's `illum_power_percentage` spans 48-100 %,
//! 4.0-8.8 W at the LDs); the power-on default is 51 % (code 15). Both addresses are fields of
//! [`RegisterMap`] for other boards.
use embedded_hal::i2c::I2c;

/// Where the power register lives and how codes map to power.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RegisterMap {
    /// 7-bit I2C device address.
    pub device: u8,
    /// Register address.
    pub register: u8,
    /// Power fraction at code 0.
    pub min_fraction: f64,
    /// Power fraction at code 255.
    pub max_fraction: f64,
}

impl Default for RegisterMap {
    /// The OPT8241 CDK map described in the module docs.
    fn default() -> Self {
        Self {
            device: 0x54,
            register: 0x01,
            min_fraction: 0.48,
            max_fraction: 1.0,
        }
    }
}

impl RegisterMap {
    /// The nearest code for a power fraction (clamped to the range).
    pub fn code_for(&self, fraction: f64) -> u8 {
        let t = (fraction - self.min_fraction) / (self.max_fraction - self.min_fraction);
        (t.clamp(0.0, 1.0) * 255.0).round() as u8
    }
    /// The power fraction of a code.
    pub fn fraction_of(&self, code: u8) -> f64 {
        self.min_fraction + f64::from(code) / 255.0 * (self.max_fraction - self.min_fraction)
    }
}

/// What the illumination loop drives.
pub trait IlluminationDriver {
    /// The driver's error.
    type Error: core::fmt::Debug;
    /// Requests a power fraction; returns the fraction actually applied (quantised, clamped).
    fn set_power(&mut self, fraction: f64) -> Result<f64, Self::Error>;
    /// The power fraction now applied.
    fn power(&mut self) -> Result<f64, Self::Error>;
    /// The smallest and largest fraction it can apply.
    fn range(&self) -> (f64, f64);
}

/// The simulator's driver: the same quantisation as the CDK's register, no bus.
#[derive(Debug, Clone)]
pub struct SimulatedDriver {
    map: RegisterMap,
    code: u8,
}

impl SimulatedDriver {
    /// At `fraction` (quantised).
    pub fn new(fraction: f64) -> Self {
        let map = RegisterMap::default();
        Self {
            code: map.code_for(fraction),
            map,
        }
    }
    /// The power-on default, 51 %.
    pub fn power_on_default() -> Self {
        Self::new(0.51)
    }
}

impl IlluminationDriver for SimulatedDriver {
    type Error = core::convert::Infallible;
    fn set_power(&mut self, fraction: f64) -> Result<f64, Self::Error> {
        self.code = self.map.code_for(fraction);
        Ok(self.map.fraction_of(self.code))
    }
    fn power(&mut self) -> Result<f64, Self::Error> {
        Ok(self.map.fraction_of(self.code))
    }
    fn range(&self) -> (f64, f64) {
        (self.map.min_fraction, self.map.max_fraction)
    }
}

/// The CDK's illumination power over I2C.
#[derive(Debug)]
pub struct I2cDriver<B> {
    bus: B,
    map: RegisterMap,
}

impl<B: I2c> I2cDriver<B> {
    /// A driver on `bus` with register map `map`.
    pub fn new(bus: B, map: RegisterMap) -> Self {
        Self { bus, map }
    }
    /// Gives the bus back.
    pub fn release(self) -> B {
        self.bus
    }
}

impl<B: I2c> IlluminationDriver for I2cDriver<B> {
    type Error = B::Error;
    /// Writes `[register, code]` to the device.
    fn set_power(&mut self, fraction: f64) -> Result<f64, Self::Error> {
        let code = self.map.code_for(fraction);
        self.bus
            .write(self.map.device, &[self.map.register, code])?;
        Ok(self.map.fraction_of(code))
    }
    /// Writes `[register]`, reads one byte.
    fn power(&mut self) -> Result<f64, Self::Error> {
        let mut buf = [0u8];
        self.bus
            .write_read(self.map.device, &[self.map.register], &mut buf)?;
        Ok(self.map.fraction_of(buf[0]))
    }
    fn range(&self) -> (f64, f64) {
        (self.map.min_fraction, self.map.max_fraction)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use embedded_hal_mock::eh1::i2c::{Mock, Transaction};

    #[test]
    fn i2c_writes_the_expected_bytes() {
        let map = RegisterMap::default();
        let expectations = [
            Transaction::write(0x54, vec![0x01, 255]),
            Transaction::write(0x54, vec![0x01, 0]),
            Transaction::write(0x54, vec![0x01, 15]),
            Transaction::write_read(0x54, vec![0x01], vec![15]),
        ];
        let mut bus = Mock::new(&expectations);
        let mut d = I2cDriver::new(bus.clone(), map);
        assert_eq!(d.set_power(1.0).unwrap(), 1.0);
        assert_eq!(d.set_power(0.2).unwrap(), 0.48, "clamped to the range");
        let p = d.set_power(0.51).unwrap();
        assert!((p - 0.51).abs() < 0.52 / 255.0);
        assert!((d.power().unwrap() - p).abs() < 1e-12);
        bus.done();
    }

    #[test]
    fn codes_round_trip() {
        let m = RegisterMap::default();
        for code in 0..=255u8 {
            assert_eq!(m.code_for(m.fraction_of(code)), code);
        }
        assert_eq!(m.code_for(0.51), 15);
        let mut s = SimulatedDriver::power_on_default();
        assert!((s.power().unwrap() - 0.51).abs() < 0.002);
    }
}
