//! A reproduction report as data: headings, prose, typed tables and figures.
//!
//! Each experiment returns a [`Report`]; `cargo xtask reproduce` writes it twice, as
//! `docs/results/<crate>.json` (every number the tables show, for checks and plots) and as
//! `docs/results/<crate>.md`, rendered from it by [`Report::to_markdown`], the one Markdown
//! renderer. A cell keeps its value and how it is shown (decimals, sign, percent), so the JSON
//! holds the number itself, not its text.
use serde::{Deserialize, Serialize};

/// One crate's reproduction.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Report {
    /// The crate (`docs/results/<crate>.*`).
    pub crate_name: String,
    /// The page's title.
    pub title: String,
    /// The content, in order.
    pub blocks: Vec<Block>,
}

/// A piece of a report.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Block {
    /// A section heading (level 2 or deeper).
    Heading {
        /// 2 = `##`.
        level: u8,
        /// Its text.
        text: String,
    },
    /// A paragraph or a list, Markdown.
    Text(String),
    /// A table.
    Table(Table),
    /// A figure beside the report.
    Figure {
        /// The file name in `docs/results/`.
        file: String,
        /// Its alternative text.
        alt: String,
    },
}

/// A table: an identifier for checks, column headings, rows of typed cells.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Table {
    /// Unique within the report (`"fig2a"`, `"water-3C"`).
    pub id: String,
    /// Column headings.
    pub columns: Vec<String>,
    /// Rows, each as long as `columns`.
    pub rows: Vec<Vec<Cell>>,
}

/// A table cell.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Cell {
    /// Text as is.
    Text(String),
    /// A number shown with `decimals` decimals (`signed`: with a `+` when positive).
    Num {
        /// The value (finite: [`num`] makes a non-finite value [`Cell::Missing`]).
        value: f64,
        /// Decimals shown.
        decimals: u8,
        /// Shown with its sign.
        #[serde(default, skip_serializing_if = "std::ops::Not::not")]
        signed: bool,
    },
    /// A fraction shown as a percentage (`0.125` with 1 decimal: `12.5 %`).
    Percent {
        /// The fraction.
        value: f64,
        /// Decimals of the percentage.
        decimals: u8,
    },
    /// A number in scientific notation with `digits` decimals (`2.350e-5`).
    Sci {
        /// The value (finite).
        value: f64,
        /// Decimals of the mantissa.
        digits: u8,
    },
    /// The best of its row or column, shown in bold.
    Best(Box<Cell>),
    /// An integer.
    Int(i64),
    /// `count of total`.
    Of {
        /// How many.
        count: u64,
        /// Out of.
        total: u64,
    },
    /// No value (`-`).
    Missing,
    /// Several values in one cell, shown `a / b / c`.
    Group(Vec<Cell>),
    /// A value with a note in parentheses: `12.3 (3C)`.
    Noted(Box<Cell>, String),
    /// Ours beside the paper's, shown `ours \| paper` (an escaped bar inside a table).
    Versus(Box<Cell>, Box<Cell>),
}

/// A number with `decimals` decimals; [`Cell::Missing`] when it is not finite.
pub fn num(value: f64, decimals: u8) -> Cell {
    if value.is_finite() {
        Cell::Num {
            value,
            decimals,
            signed: false,
        }
    } else {
        Cell::Missing
    }
}

/// A number with its sign (`+1.25`); [`Cell::Missing`] when it is not finite.
pub fn signed(value: f64, decimals: u8) -> Cell {
    match num(value, decimals) {
        Cell::Num {
            value, decimals, ..
        } => Cell::Num {
            value,
            decimals,
            signed: true,
        },
        other => other,
    }
}

/// A fraction as a percentage; [`Cell::Missing`] when it is not finite.
pub fn percent(value: f64, decimals: u8) -> Cell {
    if value.is_finite() {
        Cell::Percent { value, decimals }
    } else {
        Cell::Missing
    }
}

/// A number in scientific notation; [`Cell::Missing`] when it is not finite.
pub fn sci(value: f64, digits: u8) -> Cell {
    if value.is_finite() {
        Cell::Sci { value, digits }
    } else {
        Cell::Missing
    }
}

/// The cell in bold: the best of its row or column.
pub fn best(cell: Cell) -> Cell {
    Cell::Best(Box::new(cell))
}

/// Text.
pub fn text(s: impl Into<String>) -> Cell {
    Cell::Text(s.into())
}

/// An integer count.
pub fn int(v: usize) -> Cell {
    Cell::Int(i64::try_from(v).unwrap_or(i64::MAX))
}

/// `count of total`.
pub fn of(count: usize, total: usize) -> Cell {
    Cell::Of {
        count: count as u64,
        total: total as u64,
    }
}

/// Several values shown `a / b / c`.
pub fn group(cells: impl IntoIterator<Item = Cell>) -> Cell {
    Cell::Group(cells.into_iter().collect())
}

/// Ours beside the paper's: `ours \| paper`.
pub fn versus(ours: Cell, paper: Cell) -> Cell {
    Cell::Versus(Box::new(ours), Box::new(paper))
}

/// A value with a note: `value (note)`.
pub fn noted(cell: Cell, note: impl Into<String>) -> Cell {
    Cell::Noted(Box::new(cell), note.into())
}

impl Cell {
    /// The Markdown text of the cell.
    pub fn render(&self) -> String {
        match self {
            Cell::Text(s) => s.clone(),
            Cell::Num {
                value,
                decimals,
                signed,
            } => {
                let d = usize::from(*decimals);
                if *signed {
                    format!("{value:+.d$}")
                } else {
                    format!("{value:.d$}")
                }
            }
            Cell::Percent { value, decimals } => {
                let d = usize::from(*decimals);
                format!("{:.d$} %", value * 100.0)
            }
            Cell::Sci { value, digits } => {
                let d = usize::from(*digits);
                format!("{value:.d$e}")
            }
            Cell::Best(cell) => format!("**{}**", cell.render()),
            Cell::Int(v) => v.to_string(),
            Cell::Of { count, total } => format!("{count} of {total}"),
            Cell::Missing => "-".to_string(),
            Cell::Group(cells) => cells
                .iter()
                .map(Cell::render)
                .collect::<Vec<_>>()
                .join(" / "),
            Cell::Noted(cell, note) => format!("{} ({note})", cell.render()),
            Cell::Versus(ours, paper) => format!("{} \\| {}", ours.render(), paper.render()),
        }
    }

    /// The numbers in the cell, in order (a group's, a noted value's; none for text).
    #[cfg(test)]
    pub fn values(&self) -> Vec<f64> {
        match self {
            Cell::Num { value, .. } | Cell::Percent { value, .. } | Cell::Sci { value, .. } => {
                vec![*value]
            }
            Cell::Best(cell) => cell.values(),
            Cell::Int(v) => vec![*v as f64],
            Cell::Of { count, .. } => vec![*count as f64],
            Cell::Group(cells) => cells.iter().flat_map(Cell::values).collect(),
            Cell::Noted(cell, _) => cell.values(),
            Cell::Versus(ours, paper) => [ours.values(), paper.values()].concat(),
            Cell::Text(_) | Cell::Missing => Vec::new(),
        }
    }
}

impl Table {
    /// An empty table with these columns.
    pub fn new<S: Into<String>>(
        id: impl Into<String>,
        columns: impl IntoIterator<Item = S>,
    ) -> Self {
        Table {
            id: id.into(),
            columns: columns.into_iter().map(Into::into).collect(),
            rows: Vec::new(),
        }
    }

    /// Adds a row (as many cells as columns: checked when the report is rendered).
    pub fn row(&mut self, cells: impl IntoIterator<Item = Cell>) {
        self.rows.push(cells.into_iter().collect());
    }

    fn render(&self, md: &mut String) {
        let line = |cells: Vec<String>| {
            let cells: Vec<String> = cells.iter().map(|c| escape_pipes(c)).collect();
            format!("| {} |\n", cells.join(" | "))
        };
        md.push_str(&line(self.columns.clone()));
        md.push_str(&format!("|{}\n", "---|".repeat(self.columns.len())));
        for r in &self.rows {
            md.push_str(&line(r.iter().map(Cell::render).collect()));
        }
    }
}

/// `s` with every `|` not already escaped written `\|` (a bare one would end the cell).
fn escape_pipes(s: &str) -> String {
    let mut out = String::with_capacity(s.len());
    let mut prev = ' ';
    for c in s.chars() {
        if c == '|' && prev != '\\' {
            out.push('\\');
        }
        out.push(c);
        prev = c;
    }
    out
}

impl Report {
    /// An empty report.
    pub fn new(crate_name: &str, title: impl Into<String>) -> Self {
        Report {
            crate_name: crate_name.to_string(),
            title: title.into(),
            blocks: Vec::new(),
        }
    }

    /// A `##` heading.
    pub fn heading(&mut self, text: impl Into<String>) {
        self.blocks.push(Block::Heading {
            level: 2,
            text: text.into(),
        });
    }

    /// A paragraph (or list) of Markdown.
    pub fn text(&mut self, text: impl Into<String>) {
        self.blocks.push(Block::Text(text.into()));
    }

    /// A table.
    pub fn table(&mut self, table: Table) {
        self.blocks.push(Block::Table(table));
    }

    /// A figure written beside the report.
    pub fn figure(&mut self, file: impl Into<String>, alt: impl Into<String>) {
        self.blocks.push(Block::Figure {
            file: file.into(),
            alt: alt.into(),
        });
    }

    /// The tables, in order.
    pub fn tables(&self) -> impl Iterator<Item = &Table> {
        self.blocks.iter().filter_map(|b| match b {
            Block::Table(t) => Some(t),
            _ => None,
        })
    }

    /// Checks the shape: unique table identifiers, every row as long as its columns.
    pub fn check(&self) -> Result<(), String> {
        let mut ids = std::collections::BTreeSet::new();
        for t in self.tables() {
            if !ids.insert(t.id.as_str()) {
                return Err(format!("{}: table id `{}` twice", self.crate_name, t.id));
            }
            if let Some((k, r)) = t
                .rows
                .iter()
                .enumerate()
                .find(|(_, r)| r.len() != t.columns.len())
            {
                return Err(format!(
                    "{}: table `{}` row {k} has {} cells for {} columns",
                    self.crate_name,
                    t.id,
                    r.len(),
                    t.columns.len()
                ));
            }
        }
        Ok(())
    }

    /// The Markdown page.
    pub fn to_markdown(&self) -> String {
        let mut md = format!("# {}\n", self.title);
        for b in &self.blocks {
            md.push('\n');
            match b {
                Block::Heading { level, text } => {
                    md.push_str(&format!("{} {text}\n", "#".repeat(usize::from(*level))));
                }
                Block::Text(t) => {
                    md.push_str(t.trim_end());
                    md.push('\n');
                }
                Block::Table(t) => t.render(&mut md),
                Block::Figure { file, alt } => md.push_str(&format!("![{alt}]({file})\n")),
            }
        }
        md
    }

    /// The JSON document.
    pub fn to_json(&self) -> Result<String, String> {
        serde_json::to_string_pretty(self)
            .map(|s| s + "\n")
            .map_err(|e| e.to_string())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample() -> Report {
        let mut r = Report::new("demo", "demo: reproduction");
        r.text("Intro.");
        r.heading("Table 1");
        let mut t = Table::new("t1", ["x", "y", "share", "score"]);
        t.row([num(1.0, 2), signed(0.5, 1), percent(0.125, 1), of(3, 9)]);
        t.row([
            text("a"),
            num(f64::NAN, 2),
            group([num(1.0, 0), int(2)]),
            noted(num(2.5, 1), "3C"),
        ]);
        t.row([
            versus(group([num(1.0, 1), num(2.0, 1)]), num(3.0, 1)),
            Cell::Missing,
            best(sci(2.35e-5, 3)),
            int(0),
        ]);
        r.table(t);
        r.figure("demo.png", "Fig. 1");
        r
    }

    #[test]
    fn markdown_shows_each_cell_as_declared() {
        let md = sample().to_markdown();
        assert_eq!(
            md,
            "# demo: reproduction\n\nIntro.\n\n## Table 1\n\n| x | y | share | score |\n|---|---|---|---|\n\
             | 1.00 | +0.5 | 12.5 % | 3 of 9 |\n| a | - | 1 / 2 | 2.5 (3C) |\n\
             | 1.0 / 2.0 \\| 3.0 | - | **2.350e-5** | 0 |\n\n![Fig. 1](demo.png)\n"
        );
    }

    #[test]
    fn a_bare_pipe_in_a_cell_is_escaped_once() {
        assert_eq!(escape_pipes("max |error|"), "max \\|error\\|");
        assert_eq!(escape_pipes("a \\| b"), "a \\| b");
        let mut t = Table::new("p", ["max |e|"]);
        t.row([Cell::Text("|x|".into())]);
        let mut md = String::new();
        t.render(&mut md);
        assert_eq!(md, "| max \\|e\\| |\n|---|\n| \\|x\\| |\n");
    }

    #[test]
    fn the_json_holds_the_numbers_and_renders_the_same_page() {
        let r = sample();
        let json = r.to_json().unwrap();
        let back: Report = serde_json::from_str(&json).unwrap();
        assert_eq!(back, r);
        assert_eq!(back.to_markdown(), r.to_markdown());
        let t = back.tables().find(|t| t.id == "t1").unwrap();
        assert_eq!(t.rows[0][2].values(), vec![0.125]);
        assert_eq!(t.rows[1][2].values(), vec![1.0, 2.0]);
        assert_eq!(t.rows[2][0].values(), vec![1.0, 2.0, 3.0]);
    }

    #[test]
    fn a_short_row_or_a_repeated_id_is_refused() {
        let mut r = sample();
        r.check().unwrap();
        let mut t = Table::new("t2", ["a", "b"]);
        t.row([int(1)]);
        r.table(t);
        assert!(
            r.check()
                .unwrap_err()
                .contains("row 0 has 1 cells for 2 columns")
        );
        let mut r = sample();
        r.table(Table::new("t1", ["a"]));
        assert!(r.check().unwrap_err().contains("`t1` twice"));
    }
}
