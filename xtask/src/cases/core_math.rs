//! core-math case kinds.
use core_math::lstsq::Lstsq;
use core_math::pid::{AntiWindup, IncrementalPid, Pid, PidParams};
use core_math::rotation::{
    euler_zyx_from_matrix, geodesic_angle, matrix_from_euler_zyx, rotation_angle,
};
use nalgebra::{DMatrix, DVector, Matrix3};
use serde_json::{Value, json};

use super::{f64s, num, rows};

fn mat_json(m: &Matrix3<f64>) -> Value {
    json!([
        [m[(0, 0)], m[(0, 1)], m[(0, 2)]],
        [m[(1, 0)], m[(1, 1)], m[(1, 2)]],
        [m[(2, 0)], m[(2, 1)], m[(2, 2)]]
    ])
}

/// z-y-x Euler angles → matrices, the decomposition of those matrices, rotation angles and
/// geodesic angles between consecutive rotations (SciPy's `'ZYX'`, `as_euler`, `magnitude`).
pub fn euler_zyx(input: &Value) -> Result<Value, String> {
    let angles = rows(input, "angles_zyx")?;
    let mats: Vec<Matrix3<f64>> = angles
        .iter()
        .map(|a| matrix_from_euler_zyx(a[0], a[1], a[2]))
        .collect();
    let euler: Vec<Value> = mats
        .iter()
        .map(|m| json!(euler_zyx_from_matrix(m).to_array()))
        .collect();
    let geo: Vec<f64> = mats
        .windows(2)
        .map(|w| geodesic_angle(&w[0], &w[1]))
        .collect();
    Ok(json!({
        "matrices": mats.iter().map(mat_json).collect::<Vec<_>>(),
        "euler_zyx": euler,
        "magnitude": mats.iter().map(rotation_angle).collect::<Vec<_>>(),
        "geodesic_consecutive": geo,
    }))
}

/// Least squares by SVD (the minimum-norm solution, NumPy's `lstsq`) on each system.
pub fn lstsq(input: &Value) -> Result<Value, String> {
    let systems = input["systems"]
        .as_array()
        .ok_or("input has no array `systems`")?;
    let mut out = Vec::new();
    for s in systems {
        let a = rows(s, "a")?;
        let b = f64s(s, "b")?;
        let (m, n) = (a.len(), a.first().map_or(0, Vec::len));
        let am = DMatrix::from_fn(m, n, |i, j| a[i][j]);
        let sol = Lstsq::svd()
            .solve(&am, &DVector::from_vec(b))
            .map_err(|e| e.to_string())?;
        out.push(json!({
            "x": sol.x.iter().collect::<Vec<_>>(),
            "rank": sol.rank,
            "singular_values": sol.singular_values,
        }));
    }
    Ok(json!({ "solutions": out }))
}

/// A PID run on a recorded (setpoint, measurement) sequence, positional and incremental.
pub fn pid_sequence(input: &Value) -> Result<Value, String> {
    let p = &input["params"];
    let aw = match p["anti_windup"].as_str().unwrap_or("clamping") {
        "none" => AntiWindup::None,
        "clamping" => AntiWindup::Clamping,
        "back_calculation" => AntiWindup::BackCalculation {
            tracking_time: num(p, "tracking_time")?,
        },
        other => return Err(format!("unknown anti_windup `{other}`")),
    };
    let prm = PidParams::new(num(p, "kp")?)
        .integral_time(num(p, "ti")?)
        .derivative_time(num(p, "td")?)
        .sample_time(num(p, "h")?)
        .derivative_filter(num(p, "n")?)
        .setpoint_weights(num(p, "b")?, num(p, "c")?)
        .output_limits(num(p, "u_min")?, num(p, "u_max")?)
        .anti_windup(aw)
        .check()
        .map_err(|e| e.to_string())?;
    let steps = rows(input, "steps")?;
    let mut pos = Pid::new(prm);
    let mut inc = IncrementalPid::new(prm, 0.0);
    let (mut up, mut ui) = (Vec::new(), Vec::new());
    for s in &steps {
        up.push(pos.update(s[0], s[1]));
        ui.push(inc.update(s[0], s[1]));
    }
    Ok(json!({ "positional": up, "incremental": ui }))
}
