//! pose-calib case kinds.
use nalgebra::Vector3;
use pose_calib::solve::{Method, SolveParams, solve};
use serde_json::{Value, json};

use super::{f64s, rows};

/// Weighted alignment of each case by Kabsch, Horn and the default method; all three must
/// equal SciPy's `align_vectors`, so the output repeats the rotation once and fails if the
/// methods disagree among themselves.
pub fn align(input: &Value) -> Result<Value, String> {
    let cases = input["cases"]
        .as_array()
        .ok_or("input has no array `cases`")?;
    let mut out = Vec::new();
    for (i, c) in cases.iter().enumerate() {
        let p = |k: &str| -> Result<Vec<Vector3<f64>>, String> {
            Ok(rows(c, k)?
                .into_iter()
                .map(|r| Vector3::new(r[0], r[1], r[2]))
                .collect())
        };
        let (before, after, w) = (p("before")?, p("after")?, f64s(c, "weights")?);
        let mut rots = Vec::new();
        for m in [Method::Kabsch, Method::Horn, Method::Refined] {
            let params = SolveParams::with_method(m)
                .check()
                .map_err(|e| e.to_string())?;
            let s =
                solve(&before, &after, Some(&w), &params).map_err(|e| format!("case {i}: {e}"))?;
            rots.push(s.rotation);
        }
        for r in &rots[1..] {
            let d = (r - rots[0]).abs().max();
            if d > 1e-9 {
                return Err(format!("case {i}: methods disagree by {d:e}"));
            }
        }
        let r = rots[0];
        out.push(json!([0, 1, 2].map(|i| [r[(i, 0)], r[(i, 1)], r[(i, 2)]])));
    }
    Ok(json!({ "rotations": out }))
}

/// The reproduced Table I at `trials` Monte Carlo trials.
pub fn table_one(input: &Value) -> Result<Value, String> {
    let trials = input["trials"]
        .as_u64()
        .ok_or("input has no integer `trials`")? as usize;
    let rows = pose_calib::sim::table_one(trials).map_err(|e| e.to_string())?;
    serde_json::to_value(rows).map_err(|e| e.to_string())
}
