//! The files of a run folder, written and read in one place: the atomic write every JSON
//! report and resolved scenario goes through, and the CSV codec of every row type
//! (`<side>.csv` rows are `arm::ArmRow`, `channel.csv` rows `channel::ChannelRecord`,
//! `trajectory.csv` has its own column contract in `trajectory`).

use anyhow::{Context, Result};
use serde::de::DeserializeOwned;
use serde::Serialize;
use std::path::Path;

/// Write `bytes` to `path` atomically: a temporary file beside it, then a rename, so a reader
/// sees the old file or the new one, never half of one.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<()> {
    let mut tmp = path.as_os_str().to_owned();
    tmp.push(".tmp");
    let tmp = std::path::PathBuf::from(tmp);
    if let Err(e) = std::fs::write(&tmp, bytes) {
        // A full disk: leave no half of it behind.
        let _ = std::fs::remove_file(&tmp);
        return Err(e).with_context(|| format!("writing {}", tmp.display()));
    }
    std::fs::rename(&tmp, path).with_context(|| format!("renaming to {}", path.display()))?;
    Ok(())
}

/// Write `text` to `path` atomically, unless it already holds exactly that (several programs
/// of one run may write the same resolved scenario while another reads it).
pub fn write_if_changed(path: &Path, text: &str) -> Result<()> {
    if std::fs::read_to_string(path).is_ok_and(|t| t == text) {
        return Ok(());
    }
    write_atomic(path, text.as_bytes())
}

/// Write a value as pretty JSON, atomically.
pub fn write_json(path: &Path, value: &impl Serialize) -> Result<()> {
    write_atomic(
        path,
        (serde_json::to_string_pretty(value)? + "\n").as_bytes(),
    )
}

/// Read a JSON file.
pub fn read_json<T: DeserializeOwned>(path: &Path) -> Result<T> {
    let text =
        std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
    serde_json::from_str(&text).with_context(|| format!("parsing {}", path.display()))
}

/// A file written a whole row at a time: rows gather in memory and reach the file only in
/// whole rows, 64 KiB or so at a time, so a program killed between two writes leaves a file
/// that ends on a complete row (a `BufWriter` flushing at its capacity would cut one in two).
/// A kill during a write can still cut it short; `teleop run` then cuts the file back to its
/// last row ([`cut_to_last_row`]). The fault campaign (`teleop chaos`) checks both.
///
/// A write that fails (a full disk) is undone: the file is cut back to the rows written
/// before it, so it still ends on a whole row, and the error names the file. After that it
/// takes no more rows (each push says so at once, holding nothing: a run that goes on
/// writing to a full disk does not grow in memory).
pub struct RowFile {
    file: std::fs::File,
    path: std::path::PathBuf,
    buf: Vec<u8>,
    /// Bytes in the file: whole rows.
    len: u64,
    /// The write that failed, said.
    failed: Option<String>,
}

/// How much a [`RowFile`] gathers before it writes.
const ROW_FILE_CHUNK: usize = 64 * 1024;

impl RowFile {
    /// Create `path`.
    pub fn create(path: &Path) -> Result<RowFile> {
        let file =
            std::fs::File::create(path).with_context(|| format!("creating {}", path.display()))?;
        Ok(RowFile {
            file,
            path: path.to_path_buf(),
            buf: Vec::with_capacity(ROW_FILE_CHUNK + 4096),
            len: 0,
            failed: None,
        })
    }

    /// Append `bytes`, one or more whole rows with their newlines.
    pub fn push(&mut self, bytes: &[u8]) -> Result<()> {
        if let Some(f) = &self.failed {
            anyhow::bail!("{f}; this row and the later ones are not written");
        }
        self.buf.extend_from_slice(bytes);
        if self.buf.len() >= ROW_FILE_CHUNK {
            self.flush()?;
        }
        Ok(())
    }

    /// Write what is gathered.
    pub fn flush(&mut self) -> Result<()> {
        use std::io::{Seek as _, Write as _};
        if let Some(f) = &self.failed {
            anyhow::bail!("{f}; the rows after it are not written");
        }
        if self.buf.is_empty() {
            return Ok(());
        }
        if let Err(e) = self.file.write_all(&self.buf) {
            self.buf = Vec::new();
            // Part of it may have landed (a short write before ENOSPC): undo it.
            let undone = self
                .file
                .set_len(self.len)
                .and_then(|()| self.file.seek(std::io::SeekFrom::Start(self.len)));
            let note = match undone {
                Ok(_) => format!("cut back to its {} bytes of whole rows", self.len),
                Err(u) => format!("and cutting it back to its whole rows failed too: {u}"),
            };
            let said = format!("writing {} ({note})", self.path.display());
            self.failed = Some(format!("{said}: {e}"));
            return Err(e).context(said);
        }
        self.len += self.buf.len() as u64;
        self.buf.clear();
        Ok(())
    }

    /// The file's path.
    pub fn path(&self) -> &Path {
        &self.path
    }
}

/// Cut `path` back to just after its last newline: a program killed while the kernel copied
/// one of its writes may leave part of it (a fatal signal can cut a `write(2)` short). Returns
/// the bytes cut; a missing file is left alone.
pub fn cut_to_last_row(path: &Path) -> Result<u64> {
    use std::io::{Read as _, Seek as _, SeekFrom};
    let Ok(mut f) = std::fs::OpenOptions::new()
        .read(true)
        .write(true)
        .open(path)
    else {
        return Ok(0);
    };
    let len = f.metadata()?.len();
    // Rows are far shorter than this: the last newline is in the tail.
    let tail = len.min(1 << 20);
    f.seek(SeekFrom::Start(len - tail))?;
    let mut buf = Vec::with_capacity(tail as usize);
    f.read_to_end(&mut buf)?;
    let keep = match buf.iter().rposition(|b| *b == b'\n') {
        Some(i) => len - tail + i as u64 + 1,
        None if tail == len => 0,
        None => return Ok(0),
    };
    if keep < len {
        f.set_len(keep)
            .with_context(|| format!("cutting {} to its last row", path.display()))?;
    }
    Ok(len - keep)
}

/// A CSV file written row by row (the header comes from the row type, with the first row),
/// a whole row at a time ([`RowFile`]).
pub struct CsvWriter<T> {
    out: RowFile,
    /// One row's bytes.
    row: Vec<u8>,
    header_written: bool,
    _rows: std::marker::PhantomData<T>,
}

impl<T: Serialize> CsvWriter<T> {
    /// Create `path`.
    pub fn create(path: &Path) -> Result<CsvWriter<T>> {
        Ok(CsvWriter {
            out: RowFile::create(path)?,
            row: Vec::with_capacity(1024),
            header_written: false,
            _rows: std::marker::PhantomData,
        })
    }

    /// Append a row.
    pub fn write(&mut self, row: &T) -> Result<()> {
        self.row.clear();
        {
            // A writer per row over the row's bytes (the `csv` crate's bytes exactly; its
            // header with the first row), so that only whole rows reach the file.
            let mut w = csv::WriterBuilder::new()
                .has_headers(!self.header_written)
                .buffer_capacity(1024)
                .from_writer(&mut self.row);
            w.serialize(row)
                .and_then(|()| Ok(w.flush()?))
                .with_context(|| format!("writing {}", self.out.path().display()))?;
        }
        self.header_written = true;
        self.out.push(&self.row)
    }

    /// Flush what is buffered.
    pub fn flush(&mut self) -> Result<()> {
        self.out.flush()
    }
}

/// Write all `rows` to `path`.
pub fn write_csv<T: Serialize>(path: &Path, rows: &[T]) -> Result<()> {
    let mut w = CsvWriter::create(path)?;
    for r in rows {
        w.write(r)?;
    }
    w.flush()
}

/// Read every row of `path`; an error names the file and the line.
pub fn read_csv<T: DeserializeOwned>(path: &Path) -> Result<Vec<T>> {
    csv_rows(path)?.collect()
}

/// The rows of a CSV file one at a time, each checked as it is read (a file of any length
/// in bounded memory); an error names the file and the row.
pub fn csv_rows<T: DeserializeOwned>(path: &Path) -> Result<impl Iterator<Item = Result<T>>> {
    let r = csv::Reader::from_path(path).with_context(|| format!("opening {}", path.display()))?;
    let path = path.to_path_buf();
    Ok(r.into_deserialize()
        .enumerate()
        .map(move |(i, row)| row.with_context(|| format!("{}: row {}", path.display(), i + 2))))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A reader that reads the file over and over while it is rewritten sees one whole
    /// version or the other, never a torn or empty one (a plain `std::fs::write` truncates
    /// first, and the reader catches it half written within a few hundred rewrites: shown by
    /// replacing `write_atomic`'s body with `std::fs::write(path, bytes)`).
    #[test]
    fn a_reader_sees_the_old_file_or_the_new_never_half_of_one() {
        let dir = std::env::temp_dir().join(format!("runfolder-atomic-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("summary.json");
        let versions: [Vec<u8>; 2] = [vec![b'a'; 1 << 20], vec![b'b'; (1 << 20) + 4096]];
        write_atomic(&path, &versions[0]).unwrap();
        let stop = std::sync::atomic::AtomicBool::new(false);
        let torn = std::thread::scope(|s| {
            let reader = s.spawn(|| {
                let mut torn = 0u32;
                while !stop.load(std::sync::atomic::Ordering::Relaxed) {
                    // A rename replaces the directory entry: the open file is whole.
                    if let Ok(b) = std::fs::read(&path) {
                        torn += (b != versions[0] && b != versions[1]) as u32;
                    }
                }
                torn
            });
            for i in 0..400 {
                write_atomic(&path, &versions[i % 2]).unwrap();
            }
            stop.store(true, std::sync::atomic::Ordering::Relaxed);
            reader.join().unwrap()
        });
        assert_eq!(torn, 0, "{torn} reads saw a file that was neither version");
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn a_file_cut_inside_a_row_is_cut_back_to_its_last_whole_row() {
        let dir = std::env::temp_dir().join(format!("rf-cut-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let p = dir.join("a.csv");
        for (text, kept, cut) in [
            ("x,y\n1,2\n3,", "x,y\n1,2\n", 2),
            ("x,y\n1,2\n", "x,y\n1,2\n", 0),
            ("x,y", "", 3),
            ("", "", 0),
        ] {
            std::fs::write(&p, text).unwrap();
            assert_eq!(super::cut_to_last_row(&p).unwrap(), cut, "{text:?}");
            assert_eq!(std::fs::read_to_string(&p).unwrap(), kept, "{text:?}");
        }
        assert_eq!(super::cut_to_last_row(&dir.join("none.csv")).unwrap(), 0);
        // Rows go to the file whole: a writer's bytes there always end on a newline.
        let mut w = super::RowFile::create(&p).unwrap();
        for _ in 0..5000 {
            w.push(b"0123456789,0123456789,0123456789\n").unwrap();
            assert!(std::fs::read(&p)
                .unwrap()
                .last()
                .is_none_or(|b| *b == b'\n'));
        }
        w.flush().unwrap();
        assert_eq!(std::fs::read(&p).unwrap().len(), 5000 * 33);
    }

    #[test]
    fn a_write_to_a_full_disk_names_the_file_and_the_reason() {
        // /dev/full answers every write with ENOSPC (a real full disk, cut back to its whole
        // rows, is the fault campaign's `disk-full`).
        let mut w = super::RowFile::create(Path::new("/dev/full")).unwrap();
        w.push(b"1,2\n").unwrap();
        let e = format!("{:#}", w.flush().unwrap_err());
        assert!(e.starts_with("writing /dev/full ("), "{e}");
        assert!(e.contains("No space left on device"), "{e}");
        // It holds no more rows, and says why.
        let again = format!("{:#}", w.push(b"3,4\n").unwrap_err());
        assert!(again.contains("No space left on device") && again.contains("not written"));
        assert!(w.buf.is_empty() && w.buf.capacity() == 0);
    }

    #[test]
    fn rows_round_trip() {
        let dir = std::env::temp_dir().join(format!("net-files-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let rows = vec![
            crate::channel::ChannelRecord {
                direction: crate::channel::Direction::MasterToSlave,
                seq: 3,
                t_send_s: 0.003,
                nominal_delay_s: 0.1 + 1e-17,
                jitter_s: 0.0,
                due_s: Some(0.103),
                fate: common::channel::Fate::Delivered,
                duplicate_due_s: Some(0.2),
                corrupted: 1,
                due_unix_ns: None,
                published_unix_ns: Some(7),
                error_us: None,
            };
            2
        ];
        let p = dir.join("c.csv");
        write_csv(&p, &rows).unwrap();
        let back: Vec<crate::channel::ChannelRecord> = read_csv(&p).unwrap();
        assert_eq!(back, rows);
        let j = dir.join("r.json");
        write_json(&j, &rows[0]).unwrap();
        let v: crate::channel::ChannelRecord = read_json(&j).unwrap();
        assert_eq!(v, rows[0]);
        let _ = std::fs::remove_dir_all(&dir);
    }
}
