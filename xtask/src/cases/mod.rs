//! The one place where crates register their regression case kinds.
//!
//! A kind turns a case's `input.json` into the JSON its `expected.json` records. Add a row to
//! [`KINDS`] and a function in this crate's module for it.
use serde_json::Value;

mod core_math;
mod ev_aggregator;
mod fire_wsn;
mod ld_thermal;
mod median_denoise;
mod pose_calib;
mod tof_ais;
mod underwater_enhance;

/// A registered case kind.
pub struct Kind {
    /// The crate (folder under `testdata/`).
    pub crate_name: &'static str,
    /// The `kind` named in `case.json`.
    pub kind: &'static str,
    /// Computes the output from the input.
    pub run: fn(&Value) -> Result<Value, String>,
}

/// Every case kind of every crate.
pub const KINDS: &[Kind] = &[
    Kind {
        crate_name: "fire-wsn",
        kind: "frames",
        run: fire_wsn::frames,
    },
    Kind {
        crate_name: "fire-wsn",
        kind: "scenario",
        run: fire_wsn::scenario,
    },
    Kind {
        crate_name: "core-math",
        kind: "euler_zyx",
        run: core_math::euler_zyx,
    },
    Kind {
        crate_name: "core-math",
        kind: "lstsq",
        run: core_math::lstsq,
    },
    Kind {
        crate_name: "core-math",
        kind: "pid_sequence",
        run: core_math::pid_sequence,
    },
    Kind {
        crate_name: "pose-calib",
        kind: "align",
        run: pose_calib::align,
    },
    Kind {
        crate_name: "pose-calib",
        kind: "table_one",
        run: pose_calib::table_one,
    },
    Kind {
        crate_name: "ld-thermal",
        kind: "closed_loop",
        run: ld_thermal::closed_loop,
    },
    Kind {
        crate_name: "median-denoise",
        kind: "median_peer",
        run: median_denoise::median_peer,
    },
    Kind {
        crate_name: "median-denoise",
        kind: "psnr_table",
        run: median_denoise::psnr_table,
    },
    Kind {
        crate_name: "ev-aggregator",
        kind: "hour_solve",
        run: ev_aggregator::hour_solve,
    },
    Kind {
        crate_name: "ev-aggregator",
        kind: "day_slr",
        run: ev_aggregator::day_slr,
    },
    Kind {
        crate_name: "tof-ais",
        kind: "closed_loop",
        run: tof_ais::closed_loop,
    },
    Kind {
        crate_name: "underwater-enhance",
        kind: "psnr_table",
        run: underwater_enhance::psnr_table,
    },
];

/// Looks a kind up.
pub fn find(crate_name: &str, kind: &str) -> Option<&'static Kind> {
    KINDS
        .iter()
        .find(|k| k.crate_name == crate_name && k.kind == kind)
}

/// Reads `v[key]` as an array of numbers.
pub fn f64s(v: &Value, key: &str) -> Result<Vec<f64>, String> {
    v[key]
        .as_array()
        .ok_or_else(|| format!("input has no array `{key}`"))?
        .iter()
        .map(|x| {
            x.as_f64()
                .ok_or_else(|| format!("`{key}` holds a non-number"))
        })
        .collect()
}

/// Reads `v[key]` as an array of number arrays.
pub fn rows(v: &Value, key: &str) -> Result<Vec<Vec<f64>>, String> {
    v[key]
        .as_array()
        .ok_or_else(|| format!("input has no array `{key}`"))?
        .iter()
        .map(|r| {
            r.as_array()
                .ok_or_else(|| format!("`{key}` holds a non-array"))?
                .iter()
                .map(|x| {
                    x.as_f64()
                        .ok_or_else(|| format!("`{key}` holds a non-number"))
                })
                .collect()
        })
        .collect()
}

/// Reads a number field.
pub fn num(v: &Value, key: &str) -> Result<f64, String> {
    v[key]
        .as_f64()
        .ok_or_else(|| format!("input has no number `{key}`"))
}
