//! Every injected fault is detected, the drive goes off within its documented time and
//! stays off, the diode never leaves its range; and no run without a fault trips.

use core_math::validate::ParamGuard;
use ld_thermal::plant::PlantParams;
use ld_thermal::protect::Fault;
use ld_thermal::sim::{ControllerKind, FaultKind, Injection, SimConfig, SimResult, simulate};
use ld_thermal::tune::{Method, auto_gains};
use serde_json::Value;

/// A 20 °C setpoint from 25 °C (Table 2's case), settled by 60 s, the fault at 60 s.
fn run(kind: FaultKind) -> SimResult {
    let g = auto_gains(&PlantParams::default(), 25.0, 20.0, Method::Simc).unwrap();
    let mut cfg = SimConfig::new(20.0, g);
    cfg.duration_s = 300.0;
    cfg.faults = vec![Injection { kind, at_s: 60.0 }];
    simulate(&cfg.check().unwrap()).unwrap()
}

/// Each fault, the faults the firmware may latch for it and the longest detection time (s)
/// `docs/ld-thermal.md` documents. A failed fan is seen only once the TEC can no longer hold
/// the setpoint (saturated drive, the temperature moving away): the firmware cannot tell
/// that from a reversed module.
const EXPECTED: [(FaultKind, &[Fault], f64); 6] = [
    (FaultKind::ThermistorOpen, &[Fault::ThermistorOpen], 0.1),
    (FaultKind::ThermistorShort, &[Fault::ThermistorShort], 0.1),
    (
        FaultKind::TecReversed,
        &[Fault::WrongSign, Fault::ThermalRunaway],
        30.0,
    ),
    (FaultKind::TecOpen, &[Fault::TecOpen], 1.0),
    (
        FaultKind::FanFailure,
        &[
            Fault::WrongSign,
            Fault::ThermalRunaway,
            Fault::OverTemperature,
        ],
        180.0,
    ),
    (FaultKind::SupplySag, &[Fault::SupplyLow], 0.1),
];

#[test]
fn every_fault_is_detected_and_the_drive_goes_off() {
    for (kind, faults, within) in EXPECTED {
        let r = run(kind);
        let f = r.faults[0];
        let (Some(got), Some(at), Some(l)) = (f.detected, f.detected_at_s, r.latched) else {
            panic!("{kind:?} not detected: {:?}", r.metrics);
        };
        assert!(faults.contains(&got), "{kind:?}: latched {got:?}");
        assert_eq!(f.code, Some(got.code()));
        let late = at - f.injected_at_s;
        eprintln!(
            "{:<16} {:<16} code {} after {late:.2} s, diode {:.2} °C then, hottest {:.2} °C",
            kind.name(),
            format!("{got:?}"),
            got.code(),
            l.diode_c,
            r.max_diode_temperature_c
        );
        assert!(late <= within, "{kind:?}: detected after {late:.2} s");
        assert_eq!(r.drive_after_fault, 0.0, "{kind:?}: drive after the fault");
        // the diode within its range when the drive went off (a failed fan then lets it
        // follow its surroundings, which no controller prevents)
        assert!(l.diode_c < 50.0, "{kind:?}: {l:?}");
        if kind != FaultKind::FanFailure {
            let hottest = r.max_diode_temperature_c;
            assert!(hottest < 50.0, "{kind:?}: {hottest}");
        }
    }
}

/// Without the protections an open thermistor reads "very cold" and heats the diode at full
/// power: the check that the test above can fail.
#[test]
fn without_protections_an_open_thermistor_overheats_the_diode() {
    let g = auto_gains(&PlantParams::default(), 25.0, 20.0, Method::Simc).unwrap();
    let mut cfg = SimConfig::new(20.0, g);
    cfg.duration_s = 300.0;
    cfg.faults = vec![Injection {
        kind: FaultKind::ThermistorOpen,
        at_s: 60.0,
    }];
    // protections that never trip: every condition must hold for 65 535 steps (655 s)
    cfg.limits.samples = u16::MAX;
    let r = simulate(&cfg.check().unwrap()).unwrap();
    assert!(r.latched.is_none(), "{:?}", r.latched);
    assert!(
        r.max_diode_temperature_c > 50.0,
        "{}",
        r.max_diode_temperature_c
    );
}

#[test]
fn no_fault_no_trip_over_the_papers_cases_and_controllers() {
    for (sp, initial, ambient) in [(20.0, 25.0, 25.0), (38.5, 25.0, 25.0), (22.0, 27.0, 27.0)] {
        let g = auto_gains(&PlantParams::default(), ambient, sp, Method::Simc).unwrap();
        for c in [
            ControllerKind::Pid,
            ControllerKind::Incremental,
            ControllerKind::OnOff,
            ControllerKind::P,
            ControllerKind::Paper,
        ] {
            let mut cfg = SimConfig::new(sp, g);
            cfg.initial_c = initial;
            cfg.ambient_c = ambient;
            cfg.controller = c;
            cfg.duration_s = 120.0;
            cfg.ambient_wave = Some((1.0, 60.0));
            let r = simulate(&cfg.check().unwrap()).unwrap();
            assert_eq!(r.latched, None, "{c:?} {initial}→{sp}");
        }
    }
}

#[test]
fn the_cli_reports_injected_faults() {
    let (code, out, err) = super::cli(&[
        "simulate",
        "--setpoint",
        "20",
        "--duration",
        "90",
        "--fault",
        "thermistor-open@60",
        "--json",
    ]);
    assert_eq!(code, 0, "{err}");
    let v: Value = serde_json::from_str(&out).unwrap();
    let f = &v["faults"][0];
    assert_eq!(f["kind"], "thermistor-open");
    assert_eq!(f["code"], 1);
    assert_eq!(f["injected_at_s"], 60.0);
    assert!(f["detected_at_s"].as_f64().unwrap() >= 60.0);
    assert_eq!(v["drive_after_fault"], 0.0);
    assert!(v["max_diode_temperature_c"].as_f64().unwrap() < 30.0);
    let (code, _, err) = super::cli(&["simulate", "--setpoint", "20", "--fault", "meteor@3"]);
    assert_eq!(code, 2);
    assert!(err.contains("unknown fault `meteor`"), "{err}");
    let (code, _, err) = super::cli(&["simulate", "--setpoint", "20", "--fault", "tec-open"]);
    assert_eq!(code, 2);
    assert!(err.contains("KIND@SECONDS"), "{err}");
}
