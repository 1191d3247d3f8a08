//! A small linear model (variables with bounds and integrality, rows, a linear objective)
//! that the MILPs are built in once, then solved through `good_lp` (microlp by default, HiGHS
//! with the `highs` feature) or written as free MPS / CPLEX LP for other solvers.
use std::fmt::Write as _;

use good_lp::{
    Expression, ProblemVariables, ResolutionError, Solution, SolverModel, Variable, variable,
};

use crate::error::Error;

/// A variable.
#[derive(Debug, Clone, PartialEq)]
pub struct Var {
    /// Name (MPS/LP identifiers: letters, digits, `_`).
    pub name: String,
    /// Lower bound.
    pub lo: f64,
    /// Upper bound.
    pub hi: f64,
    /// Integer (binary when the bounds are 0 and 1).
    pub integer: bool,
}

/// A row's sense.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Sense {
    /// `≤`.
    Le,
    /// `≥`.
    Ge,
    /// `=`.
    Eq,
}

/// A row `Σ a_k x_k (sense) rhs`.
#[derive(Debug, Clone, PartialEq)]
pub struct Row {
    /// Name.
    pub name: String,
    /// `(variable, coefficient)`.
    pub terms: Vec<(usize, f64)>,
    /// Sense.
    pub sense: Sense,
    /// Right-hand side.
    pub rhs: f64,
}

/// A linear model to maximise.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Model {
    /// Variables.
    pub vars: Vec<Var>,
    /// Rows.
    pub rows: Vec<Row>,
    /// Objective `(variable, coefficient)`, maximised.
    pub objective: Vec<(usize, f64)>,
    /// Objective constant.
    pub constant: f64,
}

/// The MILP backend.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Backend {
    /// microlp (pure Rust), the default.
    #[default]
    Microlp,
    /// HiGHS (feature `highs`).
    #[cfg(feature = "highs")]
    Highs,
}

/// What a solve returned.
#[derive(Debug, Clone, PartialEq)]
pub struct Solved {
    /// Variable values.
    pub values: Vec<f64>,
    /// Objective.
    pub objective: f64,
    /// Whether the solver proved the objective optimal within [`MIP_GAP`] (not stopped by its
    /// time limit).
    pub proven: bool,
}

impl Backend {
    /// HiGHS when the crate is built with `highs`, else microlp.
    pub fn best_available() -> Self {
        #[cfg(feature = "highs")]
        return Backend::Highs;
        #[cfg(not(feature = "highs"))]
        Backend::Microlp
    }
}

/// Relative MIP gap at which a solve counts as proven (HiGHS's default is 1e-4).
pub const MIP_GAP: f32 = 1e-6;

/// Adds the rows, the limit and the start to a backend's model, solves it, and returns the
/// values and whether they are proven optimal.
fn finish<M>(
    m: M,
    rows: impl IntoIterator<Item = good_lp::Constraint>,
    xs: &[Variable],
    time_limit_s: Option<f64>,
    start: Option<&[f64]>,
) -> Result<(Vec<f64>, bool), Error>
where
    M: SolverModel<Error = ResolutionError>
        + good_lp::WithTimeLimit
        + good_lp::WithInitialSolution
        + good_lp::WithMipGap,
{
    let mut m = m
        .with_all(rows)
        .with_mip_gap(MIP_GAP)
        .map_err(|e| Error::Solver(e.to_string()))?;
    if let Some(t) = time_limit_s {
        m = m.with_time_limit(t);
    }
    if let Some(x) = start {
        m = m.with_initial_solution(xs.iter().copied().zip(x.iter().copied()));
    }
    let sol = m.solve().map_err(|e| Error::Solver(e.to_string()))?;
    Ok((
        xs.iter().map(|v| sol.value(*v)).collect(),
        matches!(
            sol.status(),
            good_lp::SolutionStatus::Optimal | good_lp::SolutionStatus::GapLimit
        ),
    ))
}

impl Model {
    /// Adds a continuous variable.
    pub fn var(&mut self, name: impl Into<String>, lo: f64, hi: f64) -> usize {
        self.vars.push(Var {
            name: name.into(),
            lo,
            hi,
            integer: false,
        });
        self.vars.len() - 1
    }
    /// Fixes variable `v` at `value` (both bounds).
    pub fn fix(&mut self, v: usize, value: f64) {
        self.vars[v].lo = value;
        self.vars[v].hi = value;
    }
    /// Adds a binary variable.
    pub fn binary(&mut self, name: impl Into<String>) -> usize {
        self.vars.push(Var {
            name: name.into(),
            lo: 0.0,
            hi: 1.0,
            integer: true,
        });
        self.vars.len() - 1
    }
    /// Adds a row.
    pub fn row(
        &mut self,
        name: impl Into<String>,
        terms: Vec<(usize, f64)>,
        sense: Sense,
        rhs: f64,
    ) {
        self.rows.push(Row {
            name: name.into(),
            terms,
            sense,
            rhs,
        });
    }
    /// Number of integer variables.
    pub fn integers(&self) -> usize {
        self.vars.iter().filter(|v| v.integer).count()
    }

    /// The objective at `x`.
    pub fn objective_at(&self, x: &[f64]) -> f64 {
        self.constant + self.objective.iter().map(|&(i, a)| a * x[i]).sum::<f64>()
    }

    /// Largest violation of a bound, a row or integrality at `x` (0 for a feasible point).
    pub fn violation(&self, x: &[f64]) -> f64 {
        let mut worst = 0.0f64;
        for (v, &xi) in self.vars.iter().zip(x) {
            worst = worst.max(v.lo - xi).max(xi - v.hi);
            if v.integer {
                worst = worst.max((xi - xi.round()).abs());
            }
        }
        for r in &self.rows {
            let lhs: f64 = r.terms.iter().map(|&(i, a)| a * x[i]).sum();
            worst = worst.max(match r.sense {
                Sense::Le => lhs - r.rhs,
                Sense::Ge => r.rhs - lhs,
                Sense::Eq => (lhs - r.rhs).abs(),
            });
        }
        worst
    }

    /// Solves with `backend` (time limit in seconds; `None`: none), from a feasible `start`
    /// if one is given (an incumbent for branch and bound).
    pub fn solve(
        &self,
        backend: Backend,
        time_limit_s: Option<f64>,
        start: Option<&[f64]>,
    ) -> Result<Solved, Error> {
        let mut pv = ProblemVariables::new();
        let xs: Vec<Variable> = self
            .vars
            .iter()
            .map(|v| {
                let d = variable().min(v.lo).max(v.hi);
                pv.add(if v.integer { d.integer() } else { d })
            })
            .collect();
        let expr =
            |terms: &[(usize, f64)]| -> Expression { terms.iter().map(|&(i, a)| a * xs[i]).sum() };
        let objective = expr(&self.objective);
        let problem = pv.maximise(objective);
        let rows = self.rows.iter().map(|r| {
            let e = expr(&r.terms);
            match r.sense {
                Sense::Le => e.leq(r.rhs),
                Sense::Ge => e.geq(r.rhs),
                Sense::Eq => e.eq(r.rhs),
            }
        });
        let (values, proven) = match backend {
            Backend::Microlp => finish(
                problem.using(good_lp::microlp),
                rows,
                &xs,
                time_limit_s,
                start,
            )?,
            #[cfg(feature = "highs")]
            Backend::Highs => finish(
                problem.using(good_lp::highs),
                rows,
                &xs,
                time_limit_s,
                start,
            )?,
        };
        Ok(Solved {
            objective: self.objective_at(&values),
            values,
            proven,
        })
    }

    /// Free MPS (`OBJSENSE MAX`; integers between `MARKER INTORG/INTEND`; every bound
    /// written explicitly).
    pub fn to_mps(&self, name: &str) -> String {
        let mut s = String::new();
        let _ = writeln!(s, "NAME {name}\nOBJSENSE\n    MAX\nROWS\n N obj");
        for r in &self.rows {
            let t = match r.sense {
                Sense::Le => 'L',
                Sense::Ge => 'G',
                Sense::Eq => 'E',
            };
            let _ = writeln!(s, " {t} {}", r.name);
        }
        // column-major coefficients, a variable's repeated terms in one row summed (MPS
        // readers differ on duplicates)
        let mut cols: Vec<Vec<(&str, f64)>> = vec![Vec::new(); self.vars.len()];
        fn add<'a>(cols: &mut [Vec<(&'a str, f64)>], i: usize, row: &'a str, a: f64) {
            match cols[i].last_mut() {
                Some((r, v)) if *r == row => *v += a,
                _ => cols[i].push((row, a)),
            }
        }
        for &(i, a) in &self.objective {
            add(&mut cols, i, "obj", a);
        }
        for r in &self.rows {
            for &(i, a) in &r.terms {
                add(&mut cols, i, &r.name, a);
            }
        }
        let _ = writeln!(s, "COLUMNS");
        let mut in_int = false;
        for (k, (v, col)) in self.vars.iter().zip(&cols).enumerate() {
            if v.integer != in_int {
                let m = if v.integer { "INTORG" } else { "INTEND" };
                let _ = writeln!(s, " MARKER{k} 'MARKER' '{m}'");
                in_int = v.integer;
            }
            if col.is_empty() {
                let _ = writeln!(s, " {} obj 0", v.name);
            }
            for (row, a) in col {
                let _ = writeln!(s, " {} {row} {a:e}", v.name);
            }
        }
        if in_int {
            let _ = writeln!(s, " MARKEREND 'MARKER' 'INTEND'");
        }
        let _ = writeln!(s, "RHS");
        for r in &self.rows {
            if r.rhs != 0.0 {
                let _ = writeln!(s, " rhs {} {:e}", r.name, r.rhs);
            }
        }
        if self.constant != 0.0 {
            // the objective constant as the negated RHS of the objective row (MPS convention)
            let _ = writeln!(s, " rhs obj {:e}", -self.constant);
        }
        let _ = writeln!(s, "BOUNDS");
        for v in &self.vars {
            if v.lo == v.hi {
                let _ = writeln!(s, " FX bnd {} {:e}", v.name, v.lo);
                continue;
            }
            if v.lo.is_finite() {
                let _ = writeln!(s, " LO bnd {} {:e}", v.name, v.lo);
            } else {
                let _ = writeln!(s, " MI bnd {}", v.name);
            }
            if v.hi.is_finite() {
                let _ = writeln!(s, " UP bnd {} {:e}", v.name, v.hi);
            }
        }
        s.push_str("ENDATA\n");
        s
    }

    /// CPLEX LP format.
    pub fn to_lp(&self, name: &str) -> String {
        let lin = |terms: &[(usize, f64)]| -> String {
            if terms.is_empty() {
                return "0".into();
            }
            let mut out = String::new();
            for (k, &(i, a)) in terms.iter().enumerate() {
                let name = &self.vars[i].name;
                let _ = match (k, a < 0.0) {
                    (0, false) => write!(out, "{:e} {name}", a),
                    (0, true) => write!(out, "-{:e} {name}", -a),
                    (_, false) => write!(out, " + {:e} {name}", a),
                    (_, true) => write!(out, " - {:e} {name}", -a),
                };
            }
            out
        };
        let mut s = format!("\\ {name}\nMaximize\n obj: {}", lin(&self.objective));
        if self.constant != 0.0 {
            let _ = write!(s, " + {:e} constant_one", self.constant);
        }
        s.push_str("\nSubject To\n");
        for r in &self.rows {
            let op = match r.sense {
                Sense::Le => "<=",
                Sense::Ge => ">=",
                Sense::Eq => "=",
            };
            let _ = writeln!(s, " {}: {} {op} {:e}", r.name, lin(&r.terms), r.rhs);
        }
        s.push_str("Bounds\n");
        for v in &self.vars {
            let lo = if v.lo.is_finite() {
                format!("{:e}", v.lo)
            } else {
                "-inf".into()
            };
            let hi = if v.hi.is_finite() {
                format!("{:e}", v.hi)
            } else {
                "+inf".into()
            };
            let _ = writeln!(s, " {lo} <= {} <= {hi}", v.name);
        }
        if self.constant != 0.0 {
            s.push_str(" constant_one = 1\n");
        }
        let ints: Vec<&str> = self
            .vars
            .iter()
            .filter(|v| v.integer)
            .map(|v| v.name.as_str())
            .collect();
        if !ints.is_empty() {
            s.push_str("General\n");
            for chunk in ints.chunks(8) {
                let _ = writeln!(s, " {}", chunk.join(" "));
            }
        }
        s.push_str("End\n");
        s
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// max 3a + 2b + 1, a + b ≤ 4, a ≤ 2.5, a integer, b ∈ [0, 3]: a = 2, b = 2 → 11
    fn small() -> Model {
        let mut m = Model::default();
        let a = m.var("a", 0.0, 2.5);
        m.vars[a].integer = true;
        let b = m.var("b", 0.0, 3.0);
        m.row("cap", vec![(a, 1.0), (b, 1.0)], Sense::Le, 4.0);
        m.objective = vec![(a, 3.0), (b, 2.0)];
        m.constant = 1.0;
        m
    }

    #[test]
    fn solves_a_small_milp_and_checks_feasibility() {
        let m = small();
        let s = m.solve(Backend::Microlp, None, None).unwrap();
        assert!((s.objective - 11.0).abs() < 1e-9, "{s:?}");
        assert!(m.violation(&s.values) < 1e-9);
        assert!(m.violation(&[2.5, 1.5]) > 0.4, "integrality counts");
        assert!(m.violation(&[2.0, 3.0]) > 0.9, "a row counts");
    }

    #[test]
    fn writers_name_every_row_and_marker() {
        let m = small();
        let mps = m.to_mps("small");
        for want in [
            "OBJSENSE",
            " L cap",
            "'INTORG'",
            " a cap 1e0",
            " rhs cap 4e0",
            " UP bnd b 3e0",
            "ENDATA",
        ] {
            assert!(mps.contains(want), "{want} missing in\n{mps}");
        }
        // a variable's repeated objective terms are written once, summed
        let mut d = small();
        d.objective.push((0, 1.5));
        assert!(
            d.to_mps("d").contains(" a obj 4.5e0\n"),
            "{}",
            d.to_mps("d")
        );
        let lp = m.to_lp("small");
        for want in [
            "Maximize",
            "cap: 1e0 a + 1e0 b <= 4e0",
            "General\n a",
            "End",
        ] {
            assert!(lp.contains(want), "{want} missing in\n{lp}");
        }
    }
}
