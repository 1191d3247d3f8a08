//! The server's database: SQLite (compiled in), WAL journal, `synchronous = FULL` (a
//! committed transaction survives a crash of the process and of the machine).
//!
//! Tables: `readings` (primary key gateway + sequence number, so a replayed reading is stored
//! once; rows arrive in key order, so inserts touch only the rightmost pages: no index by node,
//! which with a thousand nodes dirtied a page per node per commit and halved the throughput),
//! `marks` (each gateway's contiguous mark: every reading up to it is stored),
//! `nodes` (each node's gateway and latest reading time), `events` (every alarm, pre-alarm, supervisory and trouble event with its latest
//! state), `commands` (every command, executed or refused, with who sent it).
use std::path::Path;

use rusqlite::{Connection, OpenFlags, params};
use serde::Serialize;

use crate::Error;
use crate::detect::{Class, Event, EventState};
use crate::frame::Record;
use crate::proto::{LoggedCommand, Reading};

const SCHEMA: &str = "
CREATE TABLE IF NOT EXISTS readings (
    gateway TEXT NOT NULL, seq INTEGER NOT NULL, node INTEGER NOT NULL, t REAL NOT NULL,
    temperature REAL, humidity REAL, co REAL, smoke REAL, flame INTEGER, battery INTEGER,
    PRIMARY KEY (gateway, seq)) WITHOUT ROWID;
CREATE TABLE IF NOT EXISTS marks (
    gateway TEXT PRIMARY KEY, contiguous INTEGER NOT NULL);
CREATE TABLE IF NOT EXISTS nodes (
    node INTEGER PRIMARY KEY, gateway TEXT NOT NULL, last_t REAL NOT NULL);
CREATE TABLE IF NOT EXISTS events (
    id INTEGER PRIMARY KEY, node INTEGER, kind TEXT NOT NULL, class TEXT NOT NULL,
    state TEXT NOT NULL, raised_at REAL NOT NULL, updated_at REAL NOT NULL, json TEXT NOT NULL);
CREATE TABLE IF NOT EXISTS commands (
    id INTEGER PRIMARY KEY, t REAL NOT NULL, role TEXT NOT NULL, peer TEXT NOT NULL,
    command TEXT NOT NULL, status TEXT NOT NULL, detail TEXT NOT NULL);
";

/// Row counts.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub struct Stats {
    /// Readings stored.
    pub readings: u64,
    /// Alarm events (any state).
    pub alarms: u64,
    /// Trouble events.
    pub troubles: u64,
    /// Every event.
    pub events: u64,
    /// Commands logged.
    pub commands: u64,
    /// Of which refused.
    pub refused: u64,
}

fn name<T: Serialize>(v: &T) -> String {
    serde_json::to_value(v)
        .ok()
        .and_then(|x| x.as_str().map(str::to_string))
        .unwrap_or_default()
}

/// A gateway's contiguous mark and the sequence numbers stored above it (readings that
/// arrived after a gap: a broker can lose messages that a TCP stream cannot).
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct Mark {
    /// Every reading `1..=contiguous` is stored.
    pub contiguous: u64,
    /// Stored above the mark, waiting for the gap to fill.
    pub above: std::collections::BTreeSet<u64>,
}

impl Mark {
    /// Adds stored sequence numbers; the mark moves over every filled gap.
    pub fn add(&mut self, seqs: impl IntoIterator<Item = u64>) {
        for s in seqs {
            if s > self.contiguous {
                self.above.insert(s);
            }
        }
        while self.above.first() == Some(&(self.contiguous + 1)) {
            self.above.pop_first();
            self.contiguous += 1;
        }
    }
}

/// An open database.
#[derive(Debug)]
pub struct Store {
    conn: Connection,
}

impl Store {
    /// Opens (creating if needed) the database at `path`.
    pub fn open(path: &Path) -> Result<Self, Error> {
        let conn = Connection::open(path)?;
        conn.pragma_update(None, "journal_mode", "WAL")?;
        conn.pragma_update(None, "synchronous", "FULL")?;
        // 64 MiB of page cache and memory-mapped reads: the readings index stays in memory
        // instead of being copied in from the OS for every insert
        conn.pragma_update(None, "cache_size", -65_536)?;
        conn.pragma_update(None, "mmap_size", 1_i64 << 30)?;
        conn.busy_timeout(std::time::Duration::from_secs(5))?;
        conn.execute_batch(SCHEMA)?;
        Ok(Self { conn })
    }

    /// Opens an existing database read-only (for statistics while a server runs).
    pub fn open_read_only(path: &Path) -> Result<Self, Error> {
        if !path.exists() {
            return Err(Error::Config(format!(
                "{}: no such database",
                path.display()
            )));
        }
        let conn = Connection::open_with_flags(path, OpenFlags::SQLITE_OPEN_READ_ONLY)?;
        conn.busy_timeout(std::time::Duration::from_secs(5))?;
        Ok(Self { conn })
    }

    /// Runs `f` in one transaction and commits it.
    pub fn transaction<T>(
        &mut self,
        f: impl FnOnce(&Connection) -> Result<T, Error>,
    ) -> Result<T, Error> {
        let tx = self.conn.transaction()?;
        let out = f(&tx)?;
        tx.commit()?;
        Ok(out)
    }

    /// Inserts readings (a replayed one is ignored); how many were new.
    pub fn insert_readings(c: &Connection, gateway: &str, rs: &[Reading]) -> Result<usize, Error> {
        let mut st = c.prepare_cached(
            "INSERT OR IGNORE INTO readings
             (gateway, seq, node, t, temperature, humidity, co, smoke, flame, battery)
             VALUES (?1, ?2, ?3, ?4, ?5, ?6, ?7, ?8, ?9, ?10)",
        )?;
        let mut n = 0;
        let mut latest: std::collections::HashMap<u16, f64> = std::collections::HashMap::new();
        for r in rs {
            let t = latest.entry(r.record.node).or_insert(r.t);
            *t = t.max(r.t);
        }
        let mut up = c.prepare_cached(
            "INSERT INTO nodes (node, gateway, last_t) VALUES (?1, ?2, ?3)
             ON CONFLICT (node) DO UPDATE SET gateway = ?2, last_t = MAX(last_t, ?3)",
        )?;
        for (node, t) in latest {
            up.execute(params![node, gateway, t])?;
        }
        for r in rs {
            let x = &r.record;
            n += st.execute(params![
                gateway,
                r.seq as i64,
                x.node,
                r.t,
                x.temperature_c,
                x.humidity_pct,
                x.co_ppm,
                x.smoke_pct_m,
                x.flame,
                x.battery_pct
            ])?;
        }
        Ok(n)
    }

    /// Writes an event's current state.
    pub fn put_event(c: &Connection, e: &Event) -> Result<(), Error> {
        let json = serde_json::to_string(e).map_err(|x| Error::Protocol(x.to_string()))?;
        c.prepare_cached(
            "INSERT INTO events (id, node, kind, class, state, raised_at, updated_at, json)
             VALUES (?1, ?2, ?3, ?4, ?5, ?6, ?7, ?8)
             ON CONFLICT (id) DO UPDATE SET state = ?5, updated_at = ?7, json = ?8",
        )?
        .execute(params![
            e.id,
            e.node,
            name(&e.kind),
            name(&e.class),
            name(&e.state),
            e.raised_at,
            e.updated_at,
            json
        ])?;
        Ok(())
    }

    /// Logs a command; its id.
    pub fn log_command(
        c: &Connection,
        t: f64,
        role: &str,
        peer: &str,
        command: &str,
        status: &str,
        detail: &str,
    ) -> Result<i64, Error> {
        c.prepare_cached(
            "INSERT INTO commands (t, role, peer, command, status, detail)
             VALUES (?1, ?2, ?3, ?4, ?5, ?6)",
        )?
        .execute(params![t, role, peer, command, status, detail])?;
        Ok(c.last_insert_rowid())
    }

    /// Updates a command's status.
    pub fn set_command(c: &Connection, id: i64, status: &str, detail: &str) -> Result<(), Error> {
        c.prepare_cached("UPDATE commands SET status = ?2, detail = ?3 WHERE id = ?1")?
            .execute(params![id, status, detail])?;
        Ok(())
    }

    /// Events not cleared, and the highest event id.
    pub fn open_events(&self) -> Result<(Vec<Event>, i64), Error> {
        let out = self.load_events("WHERE state != ?1", [name(&EventState::Cleared)])?;
        let max: Option<i64> = self
            .conn
            .query_row("SELECT MAX(id) FROM events", [], |r| r.get(0))?;
        Ok((out, max.unwrap_or(0)))
    }

    /// Each node's latest reading time.
    pub fn last_seen(&self) -> Result<Vec<(u16, f64)>, Error> {
        let mut st = self.conn.prepare("SELECT node, last_t FROM nodes")?;
        let rows = st.query_map([], |r| Ok((r.get::<_, u16>(0)?, r.get::<_, f64>(1)?)))?;
        Ok(rows.collect::<Result<_, _>>()?)
    }

    /// The sequence numbers stored for a gateway, ascending.
    pub fn sequences(&self, gateway: &str) -> Result<Vec<u64>, Error> {
        let mut st = self
            .conn
            .prepare("SELECT seq FROM readings WHERE gateway = ?1 ORDER BY seq")?;
        let rows = st.query_map([gateway], |r| r.get::<_, i64>(0))?;
        Ok(rows
            .map(|r| r.map(|x| x as u64))
            .collect::<Result<_, _>>()?)
    }

    /// Every event ever raised, by id.
    pub fn events(&self) -> Result<Vec<Event>, Error> {
        self.load_events("", [])
    }

    /// The events a `where` clause (with its parameters) selects from `events`, by id.
    fn load_events(
        &self,
        filter: &str,
        params: impl rusqlite::Params,
    ) -> Result<Vec<Event>, Error> {
        let sql = format!("SELECT json FROM events {filter} ORDER BY id");
        let mut st = self.conn.prepare(&sql)?;
        let rows = st.query_map(params, |r| r.get::<_, String>(0))?;
        let mut out = Vec::new();
        for j in rows {
            let j = j?;
            out.push(serde_json::from_str(&j).map_err(|e| Error::Protocol(format!("{e}: {j}")))?);
        }
        Ok(out)
    }

    /// The mark of `gateway` as stored (a database from before marks: computed once from the
    /// readings).
    pub fn mark(c: &Connection, gateway: &str) -> Result<Mark, Error> {
        let stored: Option<i64> = c
            .query_row(
                "SELECT contiguous FROM marks WHERE gateway = ?1",
                [gateway],
                |r| r.get(0),
            )
            .map(Some)
            .or_else(|e| match e {
                rusqlite::Error::QueryReturnedNoRows => Ok(None),
                e => Err(e),
            })?;
        let from = stored.unwrap_or(0);
        let mut st = c.prepare_cached(
            "SELECT seq FROM readings WHERE gateway = ?1 AND seq > ?2 ORDER BY seq",
        )?;
        let rows = st.query_map(params![gateway, from], |r| r.get::<_, i64>(0))?;
        let mut m = Mark {
            contiguous: from as u64,
            ..Mark::default()
        };
        m.add(
            rows.map(|r| r.map(|x| x as u64))
                .collect::<Result<Vec<_>, _>>()?,
        );
        Ok(m)
    }

    /// Stores the mark of `gateway`.
    pub fn set_mark(c: &Connection, gateway: &str, contiguous: u64) -> Result<(), Error> {
        c.prepare_cached(
            "INSERT INTO marks (gateway, contiguous) VALUES (?1, ?2)
             ON CONFLICT (gateway) DO UPDATE SET contiguous = ?2",
        )?
        .execute(params![gateway, contiguous as i64])?;
        Ok(())
    }

    /// The latest `limit` refused commands, newest first.
    pub fn refused(c: &Connection, limit: usize) -> Result<Vec<LoggedCommand>, Error> {
        Self::load_commands(
            c,
            "WHERE status = 'refused' ORDER BY id DESC LIMIT ?1",
            [limit as i64],
        )
    }

    /// The commands a `where … order by …` clause (with its parameters) selects.
    fn load_commands(
        c: &Connection,
        clause: &str,
        params: impl rusqlite::Params,
    ) -> Result<Vec<LoggedCommand>, Error> {
        let sql =
            format!("SELECT id, t, role, peer, command, status, detail FROM commands {clause}");
        let mut st = c.prepare_cached(&sql)?;
        let rows = st.query_map(params, |r| {
            Ok(LoggedCommand {
                id: r.get(0)?,
                t: r.get(1)?,
                role: r.get(2)?,
                peer: r.get(3)?,
                command: r.get(4)?,
                status: r.get(5)?,
                detail: r.get(6)?,
            })
        })?;
        Ok(rows.collect::<Result<_, _>>()?)
    }

    /// Each gateway's latest `per_gateway` readings (by the primary key: no scan), in sequence
    /// order.
    pub fn recent(&self, per_gateway: u64) -> Result<Vec<(String, Reading)>, Error> {
        let mut gw = self.conn.prepare("SELECT DISTINCT gateway FROM nodes")?;
        let gateways: Vec<String> = gw.query_map([], |r| r.get(0))?.collect::<Result<_, _>>()?;
        let mut st = self.conn.prepare(
            "SELECT seq, node, t, temperature, humidity, co, smoke, flame, battery FROM readings
             WHERE gateway = ?1
               AND seq > (SELECT MAX(seq) FROM readings WHERE gateway = ?1) - ?2
             ORDER BY seq",
        )?;
        let mut out = Vec::new();
        for g in gateways {
            let rows = st.query_map(params![g, per_gateway as i64], |r| {
                Ok(Reading {
                    seq: r.get::<_, i64>(0)? as u64,
                    t: r.get(2)?,
                    record: Record {
                        node: r.get(1)?,
                        temperature_c: r.get(3)?,
                        humidity_pct: r.get(4)?,
                        co_ppm: r.get(5)?,
                        smoke_pct_m: r.get(6)?,
                        flame: r.get(7)?,
                        battery_pct: r.get(8)?,
                    },
                })
            })?;
            for r in rows {
                out.push((g.clone(), r?));
            }
        }
        Ok(out)
    }

    /// Logged commands: (role, command, status, detail), by id.
    pub fn commands(&self) -> Result<Vec<(String, String, String, String)>, Error> {
        let all = Self::load_commands(&self.conn, "ORDER BY id", [])?;
        Ok(all
            .into_iter()
            .map(|c| (c.role, c.command, c.status, c.detail))
            .collect())
    }

    /// Row counts.
    pub fn stats(&self) -> Result<Stats, Error> {
        let count = |sql: &str| -> Result<u64, Error> {
            Ok(self.conn.query_row(sql, [], |r| r.get::<_, i64>(0))? as u64)
        };
        let class = |c: Class| -> Result<u64, Error> {
            Ok(self.conn.query_row(
                "SELECT COUNT(*) FROM events WHERE class = ?1",
                [name(&c)],
                |r| r.get::<_, i64>(0),
            )? as u64)
        };
        Ok(Stats {
            readings: count("SELECT COUNT(*) FROM readings")?,
            alarms: class(Class::Alarm)?,
            troubles: class(Class::Trouble)?,
            events: count("SELECT COUNT(*) FROM events")?,
            commands: count("SELECT COUNT(*) FROM commands")?,
            refused: count("SELECT COUNT(*) FROM commands WHERE status = 'refused'")?,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_mark_moves_only_over_what_is_contiguous() {
        let mut m = Mark::default();
        m.add([1, 2, 3, 7, 8]);
        assert_eq!((m.contiguous, m.above.len()), (3, 2));
        m.add([2, 5]); // a replay and another island
        assert_eq!((m.contiguous, m.above.len()), (3, 3));
        m.add([4, 6]);
        assert_eq!((m.contiguous, m.above.len()), (8, 0));
    }

    #[test]
    fn a_stored_mark_and_the_readings_above_it_come_back() {
        let dir = std::env::temp_dir().join(format!("fire-wsn-mark-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        let mut s = Store::open(&dir.join("m.db")).unwrap();
        let r = |seq| Reading {
            seq,
            t: seq as f64,
            record: Record {
                node: 1,
                temperature_c: Some(20.0),
                humidity_pct: None,
                co_ppm: None,
                smoke_pct_m: None,
                flame: None,
                battery_pct: None,
            },
        };
        s.transaction(|c| {
            // a database from before marks: no row in `marks`
            Store::insert_readings(c, "g", &[r(1), r(2), r(4)])?;
            assert_eq!(Store::mark(c, "g")?.contiguous, 2);
            Store::set_mark(c, "g", 2)?;
            Store::insert_readings(c, "g", &[r(3)])?;
            let m = Store::mark(c, "g")?;
            assert_eq!((m.contiguous, m.above.len()), (4, 0));
            Ok(())
        })
        .unwrap();
        let _ = std::fs::remove_dir_all(&dir);
    }
}
