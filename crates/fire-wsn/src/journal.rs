//! The gateway's spool: every reading is numbered and written to disk (`fsync`) before it is
//! sent, and dropped only once the server has acknowledged it (committed). After a crash of
//! the gateway, of the link or of the server, the unacknowledged rest is sent again.
//!
//! Files in the spool directory: `journal.jsonl` (one reading per line, in sequence order),
//! `acked` (the highest acknowledged sequence number) and `epoch` (the numbering's epoch). A
//! torn last line (a crash mid-write) is cut off on open. The journal is emptied whenever
//! everything is acknowledged and compacted when it grows past [`COMPACT_BYTES`] with readings
//! still pending. `acked` and `epoch` are replaced atomically (written, synced, renamed, the
//! directory synced).
//!
//! # Epochs
//! Sequence numbers count within an *epoch*, and the server keys readings by (gateway, epoch,
//! sequence number). Whenever the journal cannot know the last number it gave (a new or wiped
//! spool; an `acked` file lost while the journal was empty), it starts a new epoch (the time of
//! day in nanoseconds, above the old one) and numbers from 1 again, so the server stores the
//! new readings instead of taking them for replays of old ones. A lost `acked` file with
//! readings still in the journal keeps the epoch: the journal's last number is the last one
//! given, and every reading in it is sent again (the server stores each once). A spool from
//! before epochs has epoch 0.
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
    epoch: u64,
}

/// Readings as journal lines.
fn lines<'a>(rs: impl IntoIterator<Item = &'a Reading>) -> Result<String, Error> {
    let mut buf = String::new();
    for r in rs {
        buf.push_str(&serde_json::to_string(r)?);
        buf.push('\n');
    }
    Ok(buf)
}

/// Replaces `dir/name` with `text` atomically and durably: a temporary file written and
/// synced, renamed over it, the directory synced (so the rename survives a power cut).
fn replace_file(dir: &Path, name: &str, text: &str) -> Result<(), Error> {
    let tmp = dir.join(format!("{name}.tmp"));
    let ctx = || tmp.display().to_string();
    let mut f = File::create(&tmp).map_err(Error::io(ctx()))?;
    f.write_all(text.as_bytes())
        .and_then(|_| f.sync_all())
        .map_err(Error::io(ctx()))?;
    std::fs::rename(&tmp, dir.join(name)).map_err(Error::io(format!("rename {}", ctx())))?;
    sync_dir(dir)
}

#[cfg(unix)]
fn sync_dir(dir: &Path) -> Result<(), Error> {
    File::open(dir)
        .and_then(|d| d.sync_all())
        .map_err(Error::io(format!("sync {}", dir.display())))
}

#[cfg(not(unix))]
fn sync_dir(_: &Path) -> Result<(), Error> {
    Ok(())
}

/// A number from one of the spool's files; `None` if the file does not exist.
fn read_number(path: &Path) -> Result<Option<u64>, Error> {
    match std::fs::read_to_string(path) {
        Ok(s) => s.trim().parse::<u64>().map(Some).map_err(|_| Error::File {
            path: path.to_path_buf(),
            reason: format!("`{}` is not a number", s.trim()),
        }),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(None),
        Err(e) => Err(Error::io(path.display().to_string())(e)),
    }
}

/// A new epoch: the time in nanoseconds since 1970, above `old`.
fn new_epoch(old: Option<u64>) -> u64 {
    let now = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_nanos() as u64)
        .unwrap_or(1);
    now.max(old.map_or(1, |o| o.saturating_add(1)))
}

impl Journal {
    /// Opens (creating) the spool in `dir`.
    pub fn open(dir: &Path) -> Result<Self, Error> {
        std::fs::create_dir_all(dir).map_err(Error::io(dir.display().to_string()))?;
        let acked_file = read_number(&dir.join("acked"))?;
        let epoch_file = read_number(&dir.join("epoch"))?;
        let acked = acked_file.unwrap_or(0);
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
        let in_journal = good > 0;
        let (epoch, acked, next_seq) = match (epoch_file, acked_file) {
            // the numbering goes on
            (Some(e), Some(_)) => (e, acked, top + 1),
            // `acked` lost: the journal's readings are sent again, numbering after its last
            (Some(e), None) if in_journal => (e, 0, top + 1),
            // a spool from before epochs: its numbering goes on in epoch 0
            (None, Some(_)) => (0, acked, top + 1),
            (None, None) if in_journal => (0, 0, top + 1),
            // nothing says which number was last (and the journal is empty): a new epoch,
            // numbered from 1
            (old, _) => (new_epoch(old), 0, 1),
        };
        // a new epoch is only chosen while `acked` is missing, so writing the epoch first
        // never pairs it with an old epoch's mark (a crash between the two files just
        // chooses another new epoch on the next open)
        if epoch_file != Some(epoch) {
            replace_file(dir, "epoch", &epoch.to_string())?;
        }
        if acked_file.is_none() {
            replace_file(dir, "acked", &acked.to_string())?;
        }
        Ok(Self {
            dir: dir.to_path_buf(),
            file,
            bytes: good,
            pending,
            acked,
            next_seq,
            epoch,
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
        replace_file(&self.dir, "acked", &seq.to_string())?;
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

    /// The epoch the sequence numbers count in.
    pub fn epoch(&self) -> u64 {
        self.epoch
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
    fn a_lost_ack_file_keeps_the_numbering_or_starts_a_new_epoch() {
        let d = tmp("lostack");
        let mut j = Journal::open(&d).unwrap();
        let e0 = j.epoch();
        assert!(e0 > 0, "a new spool has a new epoch");
        j.append(1.0, &[rec(1), rec(2), rec(3)]).unwrap();
        j.ack(2).unwrap();
        drop(j);
        // readings still in the journal: same epoch, all of it again, numbering after it
        std::fs::remove_file(d.join("acked")).unwrap();
        let mut j = Journal::open(&d).unwrap();
        assert_eq!(j.epoch(), e0);
        let seqs = |j: &Journal| j.pending().iter().map(|r| r.seq).collect::<Vec<_>>();
        assert_eq!(seqs(&j), vec![1, 2, 3]);
        assert_eq!(j.next_seq(), 4);
        j.ack(3).unwrap(); // everything acknowledged: the journal is emptied
        drop(j);
        // now nothing says which number was last: a new epoch from 1
        std::fs::remove_file(d.join("acked")).unwrap();
        let mut j = Journal::open(&d).unwrap();
        assert!(j.epoch() > e0, "{} after {e0}", j.epoch());
        assert_eq!(j.append(2.0, &[rec(4)]).unwrap()[0].seq, 1);
        let e1 = j.epoch();
        drop(j);
        // a wiped spool: a new epoch too
        std::fs::remove_dir_all(&d).unwrap();
        let j = Journal::open(&d).unwrap();
        assert!(j.epoch() > e1);
        assert_eq!(j.next_seq(), 1);
        // an intact spool keeps its epoch
        let e2 = j.epoch();
        drop(j);
        assert_eq!(Journal::open(&d).unwrap().epoch(), e2);
        let _ = std::fs::remove_dir_all(&d);
    }

    #[test]
    fn a_spool_from_before_epochs_goes_on_in_epoch_0() {
        let d = tmp("legacy");
        std::fs::create_dir_all(&d).unwrap();
        std::fs::write(d.join("acked"), "41").unwrap();
        let r = Reading {
            seq: 42,
            t: 1.0,
            record: rec(1),
        };
        std::fs::write(d.join("journal.jsonl"), lines([&r]).unwrap()).unwrap();
        let j = Journal::open(&d).unwrap();
        assert_eq!((j.epoch(), j.acked(), j.next_seq()), (0, 41, 43));
        assert_eq!(std::fs::read_to_string(d.join("epoch")).unwrap(), "0");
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
