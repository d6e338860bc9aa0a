//! `channel.csv`: one [`ChannelRecord`] per sample, what the channel did to it. The model's
//! columns come from `common::channel::SampleFate` and agree between the channel emulator and
//! `teleop sim --delay-model sampled` for the same scenario and seed; the last three are the
//! emulator's real-time measurements.

use common::channel::{Fate, SampleFate};
use common::Side;
use serde::{Deserialize, Serialize};

/// A direction of the channel, as files name it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Direction {
    /// `Tm`: the master's samples.
    MasterToSlave,
    /// `Ts`: the slave's samples.
    SlaveToMaster,
}

impl Direction {
    /// `master_to_slave` or `slave_to_master`.
    pub fn name(self) -> &'static str {
        common::channel::direction_name(self.sender())
    }

    /// The sender.
    pub fn sender(self) -> Side {
        match self {
            Direction::MasterToSlave => Side::Master,
            Direction::SlaveToMaster => Side::Slave,
        }
    }
}

impl From<Side> for Direction {
    fn from(side: Side) -> Direction {
        match side {
            Side::Master => Direction::MasterToSlave,
            Side::Slave => Direction::SlaveToMaster,
        }
    }
}

impl std::fmt::Display for Direction {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

impl PartialEq<&str> for Direction {
    fn eq(&self, other: &&str) -> bool {
        self.name() == *other
    }
}

/// One `channel.csv` row: what happened to one sample. Written by the channel emulator and by
/// `teleop sim --delay-model sampled`; the model's columns (up to `corrupted`) agree between
/// the two for the same scenario and seed, the last three are the emulator's real-time
/// measurements of the first copy (empty offline).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ChannelRecord {
    /// `master_to_slave` or `slave_to_master`.
    pub direction: Direction,
    /// The sender's sequence number.
    pub seq: u64,
    /// Simulation time of sending, s.
    pub t_send_s: f64,
    /// `T` of the sample, s.
    pub nominal_delay_s: f64,
    /// The jitter of the first copy, s.
    pub jitter_s: f64,
    /// Due time of the first copy (simulation time, s); empty if nothing was sent.
    pub due_s: Option<f64>,
    /// The sample's fate.
    pub fate: Fate,
    /// Due time of the duplicate, if the channel sent one.
    #[serde(default)]
    pub duplicate_due_s: Option<f64>,
    /// The first copy was corrupted (1) or not (0).
    #[serde(default)]
    pub corrupted: u8,
    /// `epoch + due`, ns since the Unix epoch (real-time runs, relayed samples).
    pub due_unix_ns: Option<u64>,
    /// When the emulator published the first copy, ns since the Unix epoch (real-time runs).
    pub published_unix_ns: Option<u64>,
    /// Publication time minus the time it was scheduled for (`due - lead`, or its arrival if
    /// later), us.
    pub error_us: Option<f64>,
}

/// The model's columns of a record, bit for bit: equal for the same scenario and seed.
pub type ModelColumns = (
    Direction,
    u64,
    u64,
    u64,
    u64,
    Option<u64>,
    Fate,
    Option<u64>,
    u8,
);

impl ChannelRecord {
    /// The row of a sample's fate, without the emulator's wall-clock columns (offline).
    pub fn of(f: &SampleFate) -> ChannelRecord {
        ChannelRecord {
            direction: Direction::from(f.from),
            seq: f.seq,
            t_send_s: f.t_send_s,
            nominal_delay_s: f.nominal_delay_s,
            jitter_s: f.jitter_s,
            due_s: f.due_s,
            fate: f.fate,
            duplicate_due_s: f.duplicate_due_s,
            corrupted: f.corrupted as u8,
            due_unix_ns: None,
            published_unix_ns: None,
            error_us: None,
        }
    }

    /// The model's columns only, for comparing runs.
    pub fn model_part(&self) -> ModelColumns {
        (
            self.direction,
            self.seq,
            self.t_send_s.to_bits(),
            self.nominal_delay_s.to_bits(),
            self.jitter_s.to_bits(),
            self.due_s.map(f64::to_bits),
            self.fate,
            self.duplicate_due_s.map(f64::to_bits),
            self.corrupted,
        )
    }
}

/// The columns of `channel.csv`, as [`ChannelRecord`]'s fields name them.
const HEADER: &str = "direction,seq,t_send_s,nominal_delay_s,jitter_s,due_s,fate,duplicate_due_s,\
corrupted,due_unix_ns,published_unix_ns,error_us\n";

/// `channel.csv` written row by row, byte for byte what the `csv` crate's serde writer makes of
/// [`ChannelRecord`] (its header with the first row, numbers by `itoa` and `ryu`, an empty
/// field for `None`; tested), without serde's per-field dispatch: the emulator writes a row per
/// sample on its scheduler's thread, and through `csv`'s serializer that was four fifths of
/// the row's cost (about 3 900 instructions a row under callgrind, against about 700 here).
pub struct Writer {
    /// Whole rows only reach the file (a killed emulator leaves no half row).
    out: crate::files::RowFile,
    line: String,
    header: bool,
}

impl Writer {
    /// Create `path` (empty until the first row).
    pub fn create(path: &std::path::Path) -> anyhow::Result<Writer> {
        Ok(Writer {
            out: crate::files::RowFile::create(path)?,
            line: String::with_capacity(256),
            header: false,
        })
    }

    /// Append a row.
    pub fn write(&mut self, r: &ChannelRecord) -> anyhow::Result<()> {
        self.line.clear();
        if !self.header {
            self.line.push_str(HEADER);
            self.header = true;
        }
        r.push_row(&mut self.line);
        self.out.push(self.line.as_bytes())
    }

    /// Flush what is buffered.
    pub fn flush(&mut self) -> anyhow::Result<()> {
        self.out.flush()
    }
}

impl ChannelRecord {
    /// Append this record's `channel.csv` line (with its newline) to `line`.
    fn push_row(&self, line: &mut String) {
        let mut int = itoa::Buffer::new();
        let mut float = ryu::Buffer::new();
        let mut f = |line: &mut String, v: Option<f64>| {
            if let Some(v) = v {
                line.push_str(float.format(v));
            }
            line.push(',');
        };
        line.push_str(self.direction.name());
        line.push(',');
        line.push_str(int.format(self.seq));
        line.push(',');
        f(line, Some(self.t_send_s));
        f(line, Some(self.nominal_delay_s));
        f(line, Some(self.jitter_s));
        f(line, self.due_s);
        line.push_str(self.fate.name());
        line.push(',');
        f(line, self.duplicate_due_s);
        line.push_str(int.format(self.corrupted));
        line.push(',');
        for v in [self.due_unix_ns, self.published_unix_ns] {
            if let Some(v) = v {
                line.push_str(int.format(v));
            }
            line.push(',');
        }
        if let Some(v) = self.error_us {
            line.push_str(float.format(v));
        }
        line.push('\n');
    }
}

/// The rows of `channel.csv` at `path`, one at a time, each checked as it is read (bounded
/// memory); an error names the file, the row and the column. A file with this program's header
/// is parsed by hand, to the same records as the `csv` crate's serde reader (tested); any other
/// header (a folder written before a column existed) goes through that reader. The judging of
/// a distributed run reads one row per sample, and through serde that was nearly half of its
/// instructions.
pub fn rows(
    path: &std::path::Path,
) -> anyhow::Result<Box<dyn Iterator<Item = anyhow::Result<ChannelRecord>> + Send>> {
    use anyhow::Context as _;
    use std::io::BufRead as _;
    let file = std::fs::File::open(path).with_context(|| format!("opening {}", path.display()))?;
    let mut lines = std::io::BufReader::new(file).lines();
    let header = match lines.next() {
        None => return Ok(Box::new(std::iter::empty())),
        Some(h) => h.with_context(|| format!("reading {}", path.display()))?,
    };
    if header != HEADER.trim_end() {
        return Ok(Box::new(crate::files::csv_rows(path)?));
    }
    let path = path.to_path_buf();
    Ok(Box::new(lines.enumerate().map(move |(i, line)| {
        let line = line.with_context(|| format!("reading {}", path.display()))?;
        parse_row(&line).map_err(|column| {
            let what = if column.is_empty() {
                "more columns than its header's 12".to_string()
            } else {
                format!("column `{column}`: not a valid value")
            };
            anyhow::anyhow!("{}: row {}: {what}", path.display(), i + 2)
        })
    })))
}

/// One line of `channel.csv` (without its newline); the error is the first bad column, or
/// empty if the row has a column too many.
fn parse_row(line: &str) -> Result<ChannelRecord, &'static str> {
    // Cut at each comma by hand: `str::split` cost half the row's instructions.
    let mut rest = Some(line);
    let mut next = |name: &'static str| -> Result<&str, &'static str> {
        let r = rest.ok_or(name)?;
        match r.as_bytes().iter().position(|&b| b == b',') {
            Some(i) => {
                rest = Some(&r[i + 1..]);
                Ok(&r[..i])
            }
            None => {
                rest = None;
                Ok(r)
            }
        }
    };
    fn num<T: std::str::FromStr>(cell: &str, name: &'static str) -> Result<T, &'static str> {
        cell.parse().map_err(|_| name)
    }
    fn opt<T: std::str::FromStr>(
        cell: &str,
        name: &'static str,
    ) -> Result<Option<T>, &'static str> {
        if cell.is_empty() {
            Ok(None)
        } else {
            num(cell, name).map(Some)
        }
    }
    let direction = match next("direction")? {
        "master_to_slave" => Direction::MasterToSlave,
        "slave_to_master" => Direction::SlaveToMaster,
        _ => return Err("direction"),
    };
    let r = ChannelRecord {
        direction,
        seq: num(next("seq")?, "seq")?,
        t_send_s: num(next("t_send_s")?, "t_send_s")?,
        nominal_delay_s: num(next("nominal_delay_s")?, "nominal_delay_s")?,
        jitter_s: num(next("jitter_s")?, "jitter_s")?,
        due_s: opt(next("due_s")?, "due_s")?,
        fate: Fate::from_name(next("fate")?).ok_or("fate")?,
        duplicate_due_s: opt(next("duplicate_due_s")?, "duplicate_due_s")?,
        corrupted: num(next("corrupted")?, "corrupted")?,
        due_unix_ns: opt(next("due_unix_ns")?, "due_unix_ns")?,
        published_unix_ns: opt(next("published_unix_ns")?, "published_unix_ns")?,
        error_us: opt(next("error_us")?, "error_us")?,
    };
    match rest {
        Some(_) => Err(""),
        None => Ok(r),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn fate() -> impl Strategy<Value = Fate> {
        proptest::sample::select(Fate::ALL.to_vec())
    }

    fn float() -> impl Strategy<Value = f64> {
        prop_oneof![
            any::<f64>(),
            -1e3f64..1e3,
            Just(0.0),
            Just(-0.0),
            Just(1e-7)
        ]
    }

    #[test]
    fn a_bad_cell_is_named() {
        let good = "master_to_slave,1,0.001,0.3,0.0,0.301,delivered,,0,5,6,1.5";
        assert!(parse_row(good).is_ok());
        for (bad, column) in [
            (
                "sideways,1,0.001,0.3,0.0,0.301,delivered,,0,5,6,1.5",
                "direction",
            ),
            (
                "master_to_slave,-1,0.001,0.3,0.0,0.301,delivered,,0,5,6,1.5",
                "seq",
            ),
            (
                "master_to_slave,1,x,0.3,0.0,0.301,delivered,,0,5,6,1.5",
                "t_send_s",
            ),
            (
                "master_to_slave,1,0.001,0.3,0.0,0.301,vanished,,0,5,6,1.5",
                "fate",
            ),
            (
                "master_to_slave,1,0.001,0.3,0.0,0.301,delivered,,0,5,6",
                "error_us",
            ),
            (
                "master_to_slave,1,0.001,0.3,0.0,0.301,delivered,,0,5,6,1.5,7",
                "",
            ),
            (
                "master_to_slave,1,0.001,0.3,0.0,0.301,delivered,,300,5,6,1.5",
                "corrupted",
            ),
        ] {
            assert_eq!(parse_row(bad).err(), Some(column), "{bad}");
        }
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(20_000))]

        /// The hand-written row is the `csv` crate's serde row, byte for byte, header included.
        #[test]
        fn rows_are_what_the_csv_crate_writes(
            master in any::<bool>(), seq in any::<u64>(), t in float(), d in float(), j in float(),
            due in proptest::option::of(float()), fate in fate(),
            dup in proptest::option::of(float()), corrupted in 0u8..2,
            due_ns in proptest::option::of(any::<u64>()), pub_ns in proptest::option::of(any::<u64>()),
            err in proptest::option::of(float()),
        ) {
            let r = ChannelRecord {
                direction: if master { Direction::MasterToSlave } else { Direction::SlaveToMaster },
                seq, t_send_s: t, nominal_delay_s: d, jitter_s: j, due_s: due, fate,
                duplicate_due_s: dup, corrupted, due_unix_ns: due_ns, published_unix_ns: pub_ns,
                error_us: err,
            };
            let mut theirs = csv::Writer::from_writer(Vec::new());
            theirs.serialize(&r).unwrap();
            theirs.serialize(&r).unwrap();
            let theirs = String::from_utf8(theirs.into_inner().unwrap()).unwrap();
            let mut ours = HEADER.to_string();
            r.push_row(&mut ours);
            r.push_row(&mut ours);
            prop_assert_eq!(&ours, &theirs);
            // Read back by hand: what the `csv` crate's serde reader reads (bit for bit, NaN
            // included, so compared as text).
            let back: Vec<ChannelRecord> = csv::Reader::from_reader(ours.as_bytes()).deserialize().collect::<Result<_, _>>().unwrap();
            let line = ours.lines().nth(1).unwrap();
            let hand = parse_row(line).unwrap();
            prop_assert_eq!(format!("{hand:?}"), format!("{:?}", back[0]));
            prop_assert_eq!(hand.model_part(), back[0].model_part());
        }
    }
}
