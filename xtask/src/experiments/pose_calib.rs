//! pose-calib: Table I by simulation, and the error-vs-angle curve.
use std::path::Path;

use pose_calib::frames::{self, PAPER_BASE_IN_TRACKER};
use pose_calib::sim::{self, TOOL_CENTRE, TOOL_TARGETS};
use pose_calib::solve::Method;

use crate::plot::{Series, line_chart};
use crate::report::{Cell, Report, Table, int, num};
use crate::reproduce::Scope;
use crate::util::err;

const TRIALS: usize = 1000;

/// Runs the experiment.
pub fn run(out: &Path, _scope: Scope) -> Result<Report, String> {
    let mut r = Report::new("pose-calib", "pose-calib: reproduction of Table I");
    r.text(format!(
        "Written by `cargo xtask reproduce pose-calib`. Simulation: the paper's `T_B^L` projected onto \
         SO(3); home orientation z-y-x (0°, 90°, 0°) (KUKA home A = 0, B = 90°, C = 0); tool targets \
         {TOOL_TARGETS:?} mm about the tool origin held at {TOOL_CENTRE:?} mm in the base; truth = \
         Table I's 6-DoF column; Leica AT9xx-class tracker noise at typical = MPE/2 as 1σ (transverse \
         7.5 µm + 3 µm/m, radial 5 µm + 0.15 µm/m) on every coordinate of both measurements; \
         {TRIALS} Monte Carlo trials per pose and method (seeded)."
    ));
    table1(&mut r)?;
    error_vs_angle(&mut r, out)?;
    Ok(r)
}

/// Table I by simulation beside the paper's columns, and what point noise explains.
fn table1(r: &mut Report) -> Result<(), String> {
    let rows = sim::table_one(TRIALS).map_err(err)?;
    let mut t = Table::new(
        "table1",
        [
            "pose",
            "paper multi-point φz, φy, φx (°)",
            "paper 6-DoF (°) = truth",
            "paper Δ geodesic (°)",
            "ours, default method, one solve (°)",
            "its error (°)",
            "MC RMS rodrigues (°)",
            "kabsch",
            "horn",
            "default",
            "predicted RMS (°)",
        ],
    );
    let f3 = |v: &[f64; 3]| Cell::Group(v.iter().map(|x| num(*x, 4)).collect());
    let mut max_rms: f64 = 0.0;
    let (mut dmin, mut dmax) = (f64::INFINITY, 0.0f64);
    for row in &rows {
        let refined = row
            .ours
            .iter()
            .find(|o| o.0 == "refined")
            .ok_or("no refined row")?;
        let rms = |name: &str| {
            row.ours
                .iter()
                .find(|o| o.0 == name)
                .map_or(f64::NAN, |o| o.3)
        };
        max_rms = max_rms.max(rms("refined"));
        if row.pose <= 9 {
            dmin = dmin.min(row.paper_difference_deg);
            dmax = dmax.max(row.paper_difference_deg);
        }
        t.row([
            int(row.pose),
            f3(&row.paper_multi_point),
            f3(&row.paper_six_dof),
            num(row.paper_difference_deg, 4),
            f3(&refined.1),
            num(refined.2, 5),
            num(rms("rodrigues"), 5),
            num(rms("kabsch"), 5),
            num(rms("horn"), 5),
            num(rms("refined"), 5),
            num(row.predicted_rms_deg, 5),
        ]);
    }
    r.table(t);
    let printed = frames::as_rotation(
        "T_B^L",
        &frames::mat3(&PAPER_BASE_IN_TRACKER),
        frames::DEFAULT_ROTATION_TOLERANCE,
    )
    .map_err(err)?;
    r.text(format!(
        "Rows 3, 5, 7 and 10 lie within 10° of pitch = 90°, where yaw and roll are individually \
         ill-conditioned: compare rotations by the geodesic column, not by Euler components.\n\n\
         **What point noise explains.** The paper's two columns differ by {dmin:.2}°–{dmax:.2}° (rows 1-9). \
         Tracker noise of this class moves our estimate by at most {max_rms:.4}° RMS (default method), \
         i.e. {:.1}%–{:.1}% of those differences; the covariance predicts the same figure. The \
         differences therefore come from elsewhere: the 6-DoF target's own orientation accuracy \
         (typically ±0.01° class), the calibration of `R_B^L` (the printed matrix has max |MᵀM − I| = {:.1e} \
         and lies {:.1e} from the nearest rotation, Frobenius), the unstated home orientation `R_E0^B`, and target placement on the \
         tool — not from the point measurements the method uses.",
        100.0 * max_rms / dmax,
        100.0 * max_rms / dmin,
        printed.report.max_orthogonality_error,
        printed.report.projection_distance
    ));
    Ok(())
}

/// RMS rotation error against the rotation angle, per method.
fn error_vs_angle(r: &mut Report, out: &Path) -> Result<(), String> {
    let angles: Vec<f64> = (0..=17)
        .map(|k| k as f64 * 10.0)
        .chain([175.0, 179.0, 179.9, 180.0])
        .collect();
    let methods = [Method::Rodrigues, Method::Kabsch, Method::Refined];
    let sigma = 0.02;
    let curves = sim::error_vs_angle(&angles, sigma, TRIALS, &methods).map_err(err)?;
    let series: Vec<Series> = methods
        .iter()
        .zip(&curves)
        .map(|(m, c)| Series {
            name: if *m == Method::Refined {
                "default (refined)".into()
            } else {
                m.name().into()
            },
            points: angles.iter().copied().zip(c.iter().copied()).collect(),
        })
        .collect();
    line_chart(
        &out.join("pose-calib-error-vs-angle.png"),
        "RMS rotation error vs rotation angle (3 targets, σ = 0.02 mm)",
        "rotation angle (deg)",
        "RMS error (deg)",
        &series,
        true,
    )?;
    r.heading("RMS rotation error vs rotation angle");
    r.text(format!(
        "The same three-target tool rotated about the axis (1, 2, 0.5)/|·| by 0°-180°, isotropic \
         σ = {sigma} mm on every coordinate, {TRIALS} trials per angle."
    ));
    r.figure("pose-calib-error-vs-angle.png", "error vs angle");
    let mut t = Table::new(
        "error-vs-angle",
        ["angle (°)", "rodrigues (°)", "kabsch (°)", "default (°)"],
    );
    for (i, a) in angles.iter().enumerate() {
        if [0.0, 90.0, 150.0, 170.0, 175.0, 179.0, 179.9, 180.0].contains(a) {
            t.row([
                num(*a, if a.fract() == 0.0 { 0 } else { 1 }),
                num(curves[0][i], 5),
                num(curves[1][i], 5),
                num(curves[2][i], 5),
            ]);
        }
    }
    r.table(t);
    r.text(
        "The paper's linear method matches the optimum at small angles, loses precision towards \
         180° (the algebraic residual weights errors by sec²(θ/2)) and breaks at 180°, where its \
         system is rank deficient; the default method equals Kabsch at every angle.",
    );
    Ok(())
}
