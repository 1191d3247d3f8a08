//! The gateway's spool: every reading is numbered and written to disk (`fsync`) before it is
//! sent, and dropped only once the server has acknowledged it (committed). After a crash of
//! the gateway, of the link or of the server, the unacknowledged rest is sent again.
//!
//! Files in the spool directory: `journal.jsonl` (one reading per line, in sequence order) and
//! `acked` (the highest acknowledged sequence number). A torn last line (a crash mid-write) is
//! cut off on open. The journal is emptied whenever everything is acknowledged and compacted
//! when it grows past [`COMPACT_BYTES`] with readings still pending.
use std::collections::VecDeque;
use std::fs::{File, OpenOptions};
use std::io::{BufRead, BufReader, Write};
use std::path::{Path, PathBuf};

use crate::Error;
use crate::frame::Record;
use crate::proto::Reading;

/// Journal size that triggers a compaction, bytes.
pub const COMPACT_BYTES: u64 = 8 << 20;

/// The spool.
#[derive(Debug)]
pub struct Journal {
    dir: PathBuf,
    file: File,
    bytes: u64,
    pending: VecDeque<Reading>,
    acked: u64,
    next_seq: u64,
}

/// Readings as journal lines.
fn lines<'a>(rs: impl IntoIterator<Item = &'a Reading>) -> Result<String, Error> {
    let mut buf = String::new();
    for r in rs {
        buf.push_str(&serde_json::to_string(r).map_err(|e| Error::Protocol(e.to_string()))?);
        buf.push('\n');
    }
    Ok(buf)
}

fn write_acked(dir: &Path, seq: u64) -> Result<(), Error> {
    let tmp = dir.join("acked.tmp");
    std::fs::write(&tmp, seq.to_string()).map_err(Error::io(tmp.display().to_string()))?;
    std::fs::rename(&tmp, dir.join("acked")).map_err(Error::io("rename acked"))
}

impl Journal {
    /// Opens (creating) the spool in `dir`.
    pub fn open(dir: &Path) -> Result<Self, Error> {
        std::fs::create_dir_all(dir).map_err(Error::io(dir.display().to_string()))?;
        let acked_path = dir.join("acked");
        let acked = match std::fs::read_to_string(&acked_path) {
            Ok(s) => s.trim().parse::<u64>().map_err(|_| {
                Error::Config(format!(
                    "{}: `{}` is not a number",
                    acked_path.display(),
                    s.trim()
                ))
            })?,
            Err(_) => 0,
        };
        let path = dir.join("journal.jsonl");
        let mut pending = VecDeque::new();
        let mut good = 0u64;
        let mut top = acked;
        if let Ok(f) = File::open(&path) {
            let mut rd = BufReader::new(f);
            let mut line = String::new();
            loop {
                line.clear();
                let n = rd
                    .read_line(&mut line)
                    .map_err(Error::io(path.display().to_string()))?;
                if n == 0 || !line.ends_with('\n') {
                    break;
                }
                let Ok(r) = serde_json::from_str::<Reading>(line.trim_end()) else {
                    break;
                };
                good += n as u64;
                top = top.max(r.seq);
                if r.seq > acked {
                    pending.push_back(r);
                }
            }
        }
        let file = OpenOptions::new()
            .create(true)
            .append(true)
            .open(&path)
            .map_err(Error::io(path.display().to_string()))?;
        file.set_len(good)
            .map_err(Error::io("cut the journal's torn tail"))?;
        Ok(Self {
            dir: dir.to_path_buf(),
            file,
            bytes: good,
            pending,
            acked,
            next_seq: top + 1,
        })
    }

    /// Numbers `records` (polled at `t`), writes and syncs them; the readings.
    pub fn append(&mut self, t: f64, records: &[Record]) -> Result<Vec<Reading>, Error> {
        let out: Vec<Reading> = records
            .iter()
            .zip(self.next_seq..)
            .map(|(r, seq)| Reading { seq, t, record: *r })
            .collect();
        self.next_seq += out.len() as u64;
        let buf = lines(&out)?;
        self.file
            .write_all(buf.as_bytes())
            .and_then(|_| self.file.sync_data())
            .map_err(Error::io("write the journal"))?;
        self.bytes += buf.len() as u64;
        self.pending.extend(out.iter().copied());
        Ok(out)
    }

    /// The server committed everything up to `seq`; how many readings that released.
    pub fn ack(&mut self, seq: u64) -> Result<usize, Error> {
        if seq <= self.acked {
            return Ok(0);
        }
        let mut n = 0;
        while self.pending.front().is_some_and(|r| r.seq <= seq) {
            self.pending.pop_front();
            n += 1;
        }
        self.acked = seq;
        write_acked(&self.dir, seq)?;
        if self.pending.is_empty() {
            self.file
                .set_len(0)
                .map_err(Error::io("empty the journal"))?;
            self.bytes = 0;
        } else if self.bytes > COMPACT_BYTES {
            self.compact()?;
        }
        Ok(n)
    }

    fn compact(&mut self) -> Result<(), Error> {
        let tmp = self.dir.join("journal.tmp");
        let buf = lines(self.pending.iter())?;
        let mut f = File::create(&tmp).map_err(Error::io(tmp.display().to_string()))?;
        f.write_all(buf.as_bytes())
            .and_then(|_| f.sync_all())
            .map_err(Error::io("write the compacted journal"))?;
        let path = self.dir.join("journal.jsonl");
        std::fs::rename(&tmp, &path).map_err(Error::io("rename the journal"))?;
        self.file = OpenOptions::new()
            .append(true)
            .open(&path)
            .map_err(Error::io(path.display().to_string()))?;
        self.bytes = buf.len() as u64;
        Ok(())
    }

    /// Readings not yet acknowledged, in order.
    pub fn pending(&self) -> &VecDeque<Reading> {
        &self.pending
    }

    /// The highest acknowledged sequence number.
    pub fn acked(&self) -> u64 {
        self.acked
    }

    /// The next sequence number.
    pub fn next_seq(&self) -> u64 {
        self.next_seq
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn rec(node: u16) -> Record {
        Record {
            node,
            temperature_c: Some(20.0),
            humidity_pct: Some(40.0),
            co_ppm: Some(1.0),
            smoke_pct_m: Some(0.0),
            flame: Some(0),
            battery_pct: None,
        }
    }

    fn tmp(name: &str) -> PathBuf {
        let d =
            std::env::temp_dir().join(format!("fire-wsn-journal-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        d
    }

    #[test]
    fn pending_readings_survive_a_reopen_and_acked_ones_do_not() {
        let d = tmp("reopen");
        let mut j = Journal::open(&d).unwrap();
        let a = j.append(1.0, &[rec(1), rec(2), rec(3)]).unwrap();
        assert_eq!(a.iter().map(|r| r.seq).collect::<Vec<_>>(), vec![1, 2, 3]);
        assert_eq!(j.ack(2).unwrap(), 2);
        drop(j);
        let mut j = Journal::open(&d).unwrap();
        assert_eq!(
            j.pending().iter().map(|r| r.seq).collect::<Vec<_>>(),
            vec![3]
        );
        assert_eq!(j.append(2.0, &[rec(4)]).unwrap()[0].seq, 4);
        assert_eq!(j.ack(4).unwrap(), 2);
        assert!(j.pending().is_empty());
        drop(j);
        // emptied, but the numbering goes on
        let mut j = Journal::open(&d).unwrap();
        assert_eq!(j.append(3.0, &[rec(5)]).unwrap()[0].seq, 5);
        let _ = std::fs::remove_dir_all(&d);
    }

    #[test]
    fn a_torn_tail_is_cut() {
        let d = tmp("torn");
        let mut j = Journal::open(&d).unwrap();
        j.append(1.0, &[rec(1), rec(2)]).unwrap();
        drop(j);
        let p = d.join("journal.jsonl");
        let mut f = OpenOptions::new().append(true).open(&p).unwrap();
        f.write_all(b"{\"seq\":3,\"t\":1.0,\"no").unwrap();
        drop(f);
        let mut j = Journal::open(&d).unwrap();
        assert_eq!(j.pending().len(), 2);
        j.append(2.0, &[rec(3)]).unwrap();
        drop(j);
        let j = Journal::open(&d).unwrap();
        assert_eq!(
            j.pending().iter().map(|r| r.seq).collect::<Vec<_>>(),
            vec![1, 2, 3]
        );
        let _ = std::fs::remove_dir_all(&d);
    }

    #[test]
    fn a_bad_ack_file_is_an_error_naming_it() {
        let d = tmp("badack");
        std::fs::create_dir_all(&d).unwrap();
        std::fs::write(d.join("acked"), "seven").unwrap();
        let e = Journal::open(&d).unwrap_err().to_string();
        assert!(e.contains("`seven` is not a number"), "{e}");
        let _ = std::fs::remove_dir_all(&d);
    }
}
