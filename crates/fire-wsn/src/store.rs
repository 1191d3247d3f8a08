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

/// A database of the first schema (readings keyed by gateway and sequence number, no epoch):
/// its tables are set aside before [`SCHEMA`] makes the current ones, then copied into epoch 0.
const MIGRATE_1_SET_ASIDE: &str = "
ALTER TABLE readings RENAME TO readings_1;
ALTER TABLE marks RENAME TO marks_1;
";
const MIGRATE_1_COPY: &str = "
INSERT INTO readings SELECT gateway, 0, seq, node, t, temperature, humidity, co, smoke, flame,
    battery FROM readings_1;
INSERT INTO marks SELECT gateway, 0, contiguous FROM marks_1;
DROP TABLE readings_1;
DROP TABLE marks_1;
";

const SCHEMA: &str = "
CREATE TABLE IF NOT EXISTS readings (
    gateway TEXT NOT NULL, epoch INTEGER NOT NULL, seq INTEGER NOT NULL, node INTEGER NOT NULL,
    t REAL NOT NULL, temperature REAL, humidity REAL, co REAL, smoke REAL, flame INTEGER,
    battery INTEGER,
    PRIMARY KEY (gateway, epoch, seq)) WITHOUT ROWID;
CREATE TABLE IF NOT EXISTS marks (
    gateway TEXT NOT NULL, epoch INTEGER NOT NULL, contiguous INTEGER NOT NULL,
    PRIMARY KEY (gateway, epoch));
CREATE TABLE IF NOT EXISTS nodes (
    node INTEGER PRIMARY KEY, gateway TEXT NOT NULL, last_t REAL NOT NULL);
CREATE TABLE IF NOT EXISTS events (
    id INTEGER PRIMARY KEY, node INTEGER, kind TEXT NOT NULL, class TEXT NOT NULL,
    state TEXT NOT NULL, raised_at REAL NOT NULL, updated_at REAL NOT NULL, json TEXT NOT NULL);
CREATE TABLE IF NOT EXISTS commands (
    id INTEGER PRIMARY KEY, t REAL NOT NULL, role TEXT NOT NULL, peer TEXT NOT NULL,
    command TEXT NOT NULL, status TEXT NOT NULL, detail TEXT NOT NULL);
";

/// One gateway's share of the readings.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct GatewayCount {
    /// The gateway.
    pub gateway: String,
    /// Readings stored from it.
    pub readings: u64,
    /// Journal epochs they came in (more than one: its numbering restarted).
    pub epochs: u64,
    /// Nodes bound to it.
    pub nodes: u64,
}

/// Row counts.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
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
    /// Per gateway, by name.
    pub gateways: Vec<GatewayCount>,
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

/// One write of a batch. The database thread collects a batch's writes and applies them in
/// one transaction ([`Store::apply`]); when the commit fails it keeps them and applies them
/// again, so nothing that was decided in memory is lost to a failed commit.
#[derive(Debug, Clone, PartialEq)]
pub enum Write {
    /// Readings of a gateway's boot epoch (a replayed one is stored once).
    Readings {
        /// The gateway.
        gateway: String,
        /// Its journal's epoch.
        epoch: u64,
        /// The readings.
        readings: Vec<Reading>,
    },
    /// A gateway's contiguous mark in an epoch.
    Mark {
        /// The gateway.
        gateway: String,
        /// The epoch.
        epoch: u64,
        /// Every reading `1..=contiguous` of the epoch is stored.
        contiguous: u64,
    },
    /// An event's current state.
    Event(Event),
    /// A new command (its id chosen by the database thread).
    Command(LoggedCommand),
    /// A command's new status.
    CommandStatus {
        /// The command.
        id: i64,
        /// `done` or `failed`.
        status: String,
        /// What the gateway said.
        detail: String,
    },
}

/// A fault-injection hook for tests: commits that fail after their writes, before the commit,
/// so the transaction rolls back as it would on a full disk or an I/O error. Clones share the
/// counts.
#[derive(Debug, Clone, Default)]
pub struct Faults(std::sync::Arc<[std::sync::atomic::AtomicU32; 2]>);

impl Faults {
    /// Makes the next `n` commits fail.
    pub fn fail_next(&self, n: u32) {
        self.0[0].store(n, std::sync::atomic::Ordering::SeqCst);
    }

    /// Makes the next `n` commits that write an alarm event fail (whatever else they hold).
    pub fn fail_alarm_commits(&self, n: u32) {
        self.0[1].store(n, std::sync::atomic::Ordering::SeqCst);
    }

    /// Failures still to come, of both kinds.
    pub fn remaining(&self) -> u32 {
        self.0
            .iter()
            .map(|c| c.load(std::sync::atomic::Ordering::SeqCst))
            .sum()
    }

    /// Whether the commit of `writes` fails (counting it).
    fn take(&self, writes: &[Write]) -> bool {
        use std::sync::atomic::Ordering::SeqCst;
        let count = |c: &std::sync::atomic::AtomicU32| {
            c.fetch_update(SeqCst, SeqCst, |n| n.checked_sub(1)).is_ok()
        };
        let alarm = writes
            .iter()
            .any(|w| matches!(w, Write::Event(e) if e.class == Class::Alarm));
        count(&self.0[0]) || (alarm && count(&self.0[1]))
    }
}

/// An open database.
#[derive(Debug)]
pub struct Store {
    conn: Connection,
    faults: Faults,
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
        let first_schema: bool = conn.query_row(
            "SELECT EXISTS (SELECT 1 FROM sqlite_master WHERE name = 'readings')
                AND NOT EXISTS (SELECT 1 FROM pragma_table_info('readings') WHERE name = 'epoch')",
            [],
            |r| r.get(0),
        )?;
        let tx = conn.unchecked_transaction()?;
        if first_schema {
            tx.execute_batch(MIGRATE_1_SET_ASIDE)?;
        }
        tx.execute_batch(SCHEMA)?;
        if first_schema {
            tx.execute_batch(MIGRATE_1_COPY)?;
        }
        tx.commit()?;
        Ok(Self {
            conn,
            faults: Faults::default(),
        })
    }

    /// Opens an existing database read-only (for statistics while a server runs).
    pub fn open_read_only(path: &Path) -> Result<Self, Error> {
        if !path.exists() {
            return Err(Error::File {
                path: path.to_path_buf(),
                reason: "no such database".into(),
            });
        }
        let conn = Connection::open_with_flags(path, OpenFlags::SQLITE_OPEN_READ_ONLY)?;
        conn.busy_timeout(std::time::Duration::from_secs(5))?;
        Ok(Self {
            conn,
            faults: Faults::default(),
        })
    }

    /// Fails commits as `faults` says (tests).
    pub fn set_faults(&mut self, faults: Faults) {
        self.faults = faults;
    }

    /// Runs a read on the connection (outside any transaction).
    pub fn read<T>(&self, f: impl FnOnce(&Connection) -> Result<T, Error>) -> Result<T, Error> {
        f(&self.conn)
    }

    /// Applies a batch's writes in one transaction and commits it; on an error nothing is
    /// written and `writes` can be applied again.
    pub fn apply(&mut self, writes: &[Write]) -> Result<(), Error> {
        let fail = self.faults.take(writes);
        self.transaction(|c| {
            for w in writes {
                match w {
                    Write::Readings {
                        gateway,
                        epoch,
                        readings,
                    } => {
                        Self::insert_readings(c, gateway, *epoch, readings)?;
                    }
                    Write::Mark {
                        gateway,
                        epoch,
                        contiguous,
                    } => Self::set_mark(c, gateway, *epoch, *contiguous)?,
                    Write::Event(e) => Self::put_event(c, e)?,
                    Write::Command(cmd) => Self::put_command(c, cmd)?,
                    Write::CommandStatus { id, status, detail } => {
                        Self::set_command(c, *id, status, detail)?
                    }
                }
            }
            if fail {
                return Err(Error::Db(rusqlite::Error::SqliteFailure(
                    rusqlite::ffi::Error::new(rusqlite::ffi::SQLITE_IOERR),
                    Some("injected commit failure".into()),
                )));
            }
            Ok(())
        })
    }

    /// The highest command id logged (0: none).
    pub fn max_command_id(&self) -> Result<i64, Error> {
        let max: Option<i64> = self
            .conn
            .query_row("SELECT MAX(id) FROM commands", [], |r| r.get(0))?;
        Ok(max.unwrap_or(0))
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
    pub fn insert_readings(
        c: &Connection,
        gateway: &str,
        epoch: u64,
        rs: &[Reading],
    ) -> Result<usize, Error> {
        let mut st = c.prepare_cached(
            "INSERT OR IGNORE INTO readings
             (gateway, epoch, seq, node, t, temperature, humidity, co, smoke, flame, battery)
             VALUES (?1, ?2, ?3, ?4, ?5, ?6, ?7, ?8, ?9, ?10, ?11)",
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
                epoch as i64,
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
        let json = serde_json::to_string(e)?;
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

    /// Logs a command under its id.
    pub fn put_command(c: &Connection, cmd: &LoggedCommand) -> Result<(), Error> {
        c.prepare_cached(
            "INSERT INTO commands (id, t, role, peer, command, status, detail)
             VALUES (?1, ?2, ?3, ?4, ?5, ?6, ?7)",
        )?
        .execute(params![
            cmd.id,
            cmd.t,
            cmd.role,
            cmd.peer,
            cmd.command,
            cmd.status,
            cmd.detail
        ])?;
        Ok(())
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

    /// Each node's gateway (the one its readings were stored from).
    pub fn bindings(&self) -> Result<Vec<(u16, String)>, Error> {
        let mut st = self.conn.prepare("SELECT node, gateway FROM nodes")?;
        let rows = st.query_map([], |r| Ok((r.get::<_, u16>(0)?, r.get::<_, String>(1)?)))?;
        Ok(rows.collect::<Result<_, _>>()?)
    }

    /// Each node's latest reading time.
    pub fn last_seen(&self) -> Result<Vec<(u16, f64)>, Error> {
        let mut st = self.conn.prepare("SELECT node, last_t FROM nodes")?;
        let rows = st.query_map([], |r| Ok((r.get::<_, u16>(0)?, r.get::<_, f64>(1)?)))?;
        Ok(rows.collect::<Result<_, _>>()?)
    }

    /// The sequence numbers stored for a gateway, ascending by epoch, then number.
    pub fn sequences(&self, gateway: &str) -> Result<Vec<u64>, Error> {
        let mut st = self
            .conn
            .prepare("SELECT seq FROM readings WHERE gateway = ?1 ORDER BY epoch, seq")?;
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
            out.push(serde_json::from_str(&j)?);
        }
        Ok(out)
    }

    /// The mark of `gateway` in `epoch` as stored (a database from before marks: computed once from the
    /// readings).
    pub fn mark(c: &Connection, gateway: &str, epoch: u64) -> Result<Mark, Error> {
        let stored: Option<i64> = c
            .query_row(
                "SELECT contiguous FROM marks WHERE gateway = ?1 AND epoch = ?2",
                params![gateway, epoch as i64],
                |r| r.get(0),
            )
            .map(Some)
            .or_else(|e| match e {
                rusqlite::Error::QueryReturnedNoRows => Ok(None),
                e => Err(e),
            })?;
        let from = stored.unwrap_or(0);
        let mut st = c.prepare_cached(
            "SELECT seq FROM readings WHERE gateway = ?1 AND epoch = ?2 AND seq > ?3 ORDER BY seq",
        )?;
        let rows = st.query_map(params![gateway, epoch as i64, from], |r| r.get::<_, i64>(0))?;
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

    /// Stores the mark of `gateway` in `epoch`.
    pub fn set_mark(
        c: &Connection,
        gateway: &str,
        epoch: u64,
        contiguous: u64,
    ) -> Result<(), Error> {
        c.prepare_cached(
            "INSERT INTO marks (gateway, epoch, contiguous) VALUES (?1, ?2, ?3)
             ON CONFLICT (gateway, epoch) DO UPDATE SET contiguous = ?3",
        )?
        .execute(params![gateway, epoch as i64, contiguous as i64])?;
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

    /// Each gateway's latest `per_gateway` readings (by the primary key, backwards: no scan), in
    /// (epoch, sequence) order.
    pub fn recent(&self, per_gateway: u64) -> Result<Vec<(String, Reading)>, Error> {
        let mut gw = self.conn.prepare("SELECT DISTINCT gateway FROM nodes")?;
        let gateways: Vec<String> = gw.query_map([], |r| r.get(0))?.collect::<Result<_, _>>()?;
        let mut st = self.conn.prepare(
            "SELECT seq, node, t, temperature, humidity, co, smoke, flame, battery FROM readings
             WHERE gateway = ?1 ORDER BY epoch DESC, seq DESC LIMIT ?2",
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
            let mut newest_first = rows.collect::<Result<Vec<_>, _>>()?;
            newest_first.reverse();
            out.extend(newest_first.into_iter().map(|r| (g.clone(), r)));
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
            gateways: self.gateway_counts()?,
        })
    }

    /// Readings, epochs and nodes per gateway.
    fn gateway_counts(&self) -> Result<Vec<GatewayCount>, Error> {
        let mut st = self.conn.prepare(
            "SELECT g, SUM(readings), SUM(epochs), SUM(nodes) FROM (
                 SELECT gateway AS g, COUNT(*) AS readings, COUNT(DISTINCT epoch) AS epochs,
                        0 AS nodes FROM readings GROUP BY gateway
                 UNION ALL
                 SELECT gateway, 0, 0, COUNT(*) FROM nodes GROUP BY gateway)
             GROUP BY g ORDER BY g",
        )?;
        let rows = st.query_map([], |r| {
            Ok(GatewayCount {
                gateway: r.get(0)?,
                readings: r.get::<_, i64>(1)? as u64,
                epochs: r.get::<_, i64>(2)? as u64,
                nodes: r.get::<_, i64>(3)? as u64,
            })
        })?;
        Ok(rows.collect::<Result<_, _>>()?)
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
            Store::insert_readings(c, "g", 7, &[r(1), r(2), r(4)])?;
            assert_eq!(Store::mark(c, "g", 7)?.contiguous, 2);
            Store::set_mark(c, "g", 7, 2)?;
            Store::insert_readings(c, "g", 7, &[r(3)])?;
            let m = Store::mark(c, "g", 7)?;
            assert_eq!((m.contiguous, m.above.len()), (4, 0));
            // another epoch of the same gateway starts from nothing
            assert_eq!(Store::mark(c, "g", 8)?, Mark::default());
            Ok(())
        })
        .unwrap();
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn a_database_of_the_first_schema_moves_into_epoch_0() {
        let dir = std::env::temp_dir().join(format!("fire-wsn-migrate-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("old.db");
        {
            let c = Connection::open(&path).unwrap();
            c.execute_batch(
                "CREATE TABLE readings (
                    gateway TEXT NOT NULL, seq INTEGER NOT NULL, node INTEGER NOT NULL,
                    t REAL NOT NULL, temperature REAL, humidity REAL, co REAL, smoke REAL,
                    flame INTEGER, battery INTEGER, PRIMARY KEY (gateway, seq)) WITHOUT ROWID;
                 CREATE TABLE marks (gateway TEXT PRIMARY KEY, contiguous INTEGER NOT NULL);
                 INSERT INTO readings VALUES ('g', 1, 5, 1.0, 20.0, NULL, NULL, NULL, NULL, NULL);
                 INSERT INTO readings VALUES ('g', 2, 5, 2.0, 21.0, NULL, NULL, NULL, NULL, NULL);
                 INSERT INTO marks VALUES ('g', 2);",
            )
            .unwrap();
        }
        let s = Store::open(&path).unwrap();
        assert_eq!(s.sequences("g").unwrap(), vec![1, 2]);
        let m = s.read(|c| Store::mark(c, "g", 0)).unwrap();
        assert_eq!(m.contiguous, 2);
        assert_eq!(s.stats().unwrap().gateways[0].epochs, 1);
        drop(s);
        // opening again changes nothing
        let s = Store::open(&path).unwrap();
        assert_eq!(s.sequences("g").unwrap(), vec![1, 2]);
        let _ = std::fs::remove_dir_all(&dir);
    }
}
