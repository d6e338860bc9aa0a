//! `trajectory.csv`: the column contract shared by `teleop sim` and `teleop run`, written and
//! read back here. Floats are written in Rust's shortest round-trip form, so reading a file
//! gives back the exact values and two identical runs give identical bytes. A run of another
//! law than the paper's has [`LAW_COLUMNS`] after the 30 columns (both sides' law signals);
//! the paper's has the 30 only, so its files are what they always were.

use anyhow::{Context, Result};
use common::sim::TrajectoryRow;
use common::tick::LawSignals;
use common::Vec2;
use std::path::Path;

/// Column names, in order. The first 17 are the documented contract; the rest are extras
/// (`fe1,fe2`: the environment's force on the slave, N; `fm1,fm2`: the coupling force the
/// master applies to the operator's handle, N).
pub const COLUMNS: [&str; 30] = [
    "t_s", "xm1", "xm2", "xs1", "xs2", "vm1", "vm2", "vs1", "vs2", "ahat_m1", "ahat_m2", "ahat_s1",
    "ahat_s2", "tm_s", "ts_s", "fh1", "fh2", "xs_at_m1", "xs_at_m2", "xm_at_s1", "xm_at_s2",
    "tau_m1", "tau_m2", "tau_s1", "tau_s2", "e_norm_m", "fe1", "fe2", "fm1", "fm2",
];

/// The law's columns, master's then slave's (`common::tick::LawSignals`; waves in sqrt(W),
/// energies in J, damping in N s/m).
pub const LAW_COLUMNS: [&str; 20] = [
    "m_wave_out1",
    "m_wave_out2",
    "m_wave_in1",
    "m_wave_in2",
    "m_wave_sent_j",
    "m_wave_used_j",
    "m_energy_in_j",
    "m_energy_out_j",
    "m_energy_observed_j",
    "m_pc_damping_n_s_m",
    "s_wave_out1",
    "s_wave_out2",
    "s_wave_in1",
    "s_wave_in2",
    "s_wave_sent_j",
    "s_wave_used_j",
    "s_energy_in_j",
    "s_energy_out_j",
    "s_energy_observed_j",
    "s_pc_damping_n_s_m",
];

/// One side's law signals in column order.
pub fn law_fields(l: &LawSignals) -> [f64; 10] {
    [
        l.wave_out[0],
        l.wave_out[1],
        l.wave_in[0],
        l.wave_in[1],
        l.wave_sent_j,
        l.wave_used_j,
        l.energy_in_j,
        l.energy_out_j,
        l.energy_observed_j,
        l.pc_damping_n_s_m,
    ]
}

fn law_of(v: &[f64]) -> LawSignals {
    LawSignals {
        wave_out: Vec2::new(v[0], v[1]),
        wave_in: Vec2::new(v[2], v[3]),
        wave_sent_j: v[4],
        wave_used_j: v[5],
        energy_in_j: v[6],
        energy_out_j: v[7],
        energy_observed_j: v[8],
        pc_damping_n_s_m: v[9],
        port_work_j: 0.0,
        damper_heat_j: 0.0,
    }
}

/// The values of a row, in column order.
pub fn fields(r: &TrajectoryRow) -> [f64; 30] {
    [
        r.t_s,
        r.x_m[0],
        r.x_m[1],
        r.x_s[0],
        r.x_s[1],
        r.v_m[0],
        r.v_m[1],
        r.v_s[0],
        r.v_s[1],
        r.a_hat_m[0],
        r.a_hat_m[1],
        r.a_hat_s[0],
        r.a_hat_s[1],
        r.tm_s,
        r.ts_s,
        r.f_h[0],
        r.f_h[1],
        r.x_s_at_master[0],
        r.x_s_at_master[1],
        r.x_m_at_slave[0],
        r.x_m_at_slave[1],
        r.tau_m[0],
        r.tau_m[1],
        r.tau_s[0],
        r.tau_s[1],
        (r.x_m - r.x_s).norm(),
        r.f_e[0],
        r.f_e[1],
        r.f_m[0],
        r.f_m[1],
    ]
}

/// `trajectory.csv` written a row at a time (a run of any length in bounded memory). Every
/// cell is a number in Rust's shortest round-trip form (`Display`), so no cell needs quoting:
/// a line is the cells joined by commas, written into one buffer reused from row to row (the
/// `csv` crate's writer allocated a `String` per cell, which was most of `teleop sim`'s time).
pub struct Writer {
    out: std::io::BufWriter<std::fs::File>,
    path: std::path::PathBuf,
    line: String,
    law: bool,
}

impl Writer {
    /// Create `path` with its header; `law`: with the law's columns (any law but the paper's).
    pub fn create(path: &Path, law: bool) -> Result<Writer> {
        let file =
            std::fs::File::create(path).with_context(|| format!("creating {}", path.display()))?;
        let header: Vec<&str> = COLUMNS
            .iter()
            .chain(LAW_COLUMNS.iter().filter(|_| law))
            .copied()
            .collect();
        let mut w = Writer {
            out: std::io::BufWriter::with_capacity(1 << 16, file),
            path: path.to_path_buf(),
            line: String::with_capacity(1024),
            law,
        };
        w.line.push_str(&header.join(","));
        w.line.push('\n');
        w.flush_line()?;
        Ok(w)
    }

    fn flush_line(&mut self) -> Result<()> {
        use std::io::Write as _;
        self.out
            .write_all(self.line.as_bytes())
            .with_context(|| format!("writing {}", self.path.display()))
    }

    /// The writer of a run of `sc`: the law's columns unless its law is the paper's.
    pub fn for_scenario(path: &Path, sc: &common::scenario::Scenario) -> Result<Writer> {
        Writer::create(path, sc.coupling != common::coupling::CouplingLaw::Paper)
    }

    /// Append a row.
    pub fn write(&mut self, r: &TrajectoryRow) -> Result<()> {
        self.line.clear();
        let mut digits = ryu::Buffer::new();
        let mut cell = |line: &mut String, v: f64| {
            if !line.is_empty() {
                line.push(',');
            }
            write_f64(line, &mut digits, v);
        };
        for v in fields(r) {
            cell(&mut self.line, v);
        }
        if self.law {
            for l in [&r.law_m, &r.law_s] {
                for v in law_fields(l) {
                    cell(&mut self.line, v);
                }
            }
        }
        self.line.push('\n');
        self.flush_line()
    }

    /// Flush everything to the file.
    pub fn finish(mut self) -> Result<()> {
        use std::io::Write as _;
        self.out
            .flush()
            .with_context(|| format!("writing {}", self.path.display()))
    }
}

/// Append `v` to `out` exactly as `Display` writes it (`v.to_string()`): the shortest digits
/// that read back to `v`, in plain decimal (never an exponent, no trailing `.0`).
///
/// The digits come from Ryu, three times faster than `Display`'s Grisu with its Dragon
/// fallback (the formatting was most of `trajectory.csv`'s cost). Both give the shortest
/// digits closest to `v`, which are unique unless `v` lies exactly halfway between two
/// candidates; there the two break the tie differently (1290534776399486.25: Ryu ".2",
/// `Display` ".3"). A tie needs `v`'s exact decimal expansion to end, at most 18 significant
/// digits long, in that 5; such values (integers beyond 10^17, or with few fraction bits for
/// their size, like that one) go to `Display`. Equal to `Display` on every value: tested on
/// random bit patterns, run-sized values and the ties.
pub fn write_f64(out: &mut String, digits: &mut ryu::Buffer, v: f64) {
    if !v.is_finite() || may_tie(v) {
        use std::fmt::Write as _;
        let _ = write!(out, "{v}");
        return;
    }
    let s = digits.format_finite(v);
    // Without an exponent Ryu writes what `Display` does, but for an integer's `.0`.
    if !s.as_bytes().contains(&b'e') {
        out.push_str(s.strip_suffix(".0").unwrap_or(s));
        return;
    }
    let (s, negative) = match s.strip_prefix('-') {
        Some(rest) => (rest, true),
        None => (s, false),
    };
    let (mantissa, exp) = match s.split_once('e') {
        Some((m, e)) => (m, e.parse::<i32>().unwrap_or(0)),
        None => (s, 0),
    };
    // `0.d1 d2 ...` times 10^point, without leading or trailing zeros (17 significant digits
    // at most, with Ryu's leading zeros).
    let (int, frac) = mantissa.split_once('.').unwrap_or((mantissa, ""));
    let mut ds = [0u8; 48];
    let mut n = 0usize;
    for d in int.bytes().chain(frac.bytes()) {
        if n < ds.len() {
            ds[n] = d;
            n += 1;
        }
    }
    let mut point = int.len() as i32 + exp;
    let lead = ds[..n].iter().take_while(|d| **d == b'0').count();
    point -= lead as i32;
    let mut end = n;
    while end > lead && ds[end - 1] == b'0' {
        end -= 1;
    }
    let ds = &ds[lead..end];
    if negative {
        out.push('-');
    }
    if ds.is_empty() {
        out.push('0');
        return;
    }
    let n = ds.len() as i32;
    // Ryu's digits are ASCII, so always UTF-8.
    let push = |out: &mut String, b: &[u8]| out.push_str(std::str::from_utf8(b).unwrap_or("?"));
    if point <= 0 {
        out.push_str("0.");
        out.extend(std::iter::repeat_n('0', (-point) as usize));
        push(out, ds);
    } else if point >= n {
        push(out, ds);
        out.extend(std::iter::repeat_n('0', (point - n) as usize));
    } else {
        push(out, &ds[..point as usize]);
        out.push('.');
        push(out, &ds[point as usize..]);
    }
}

/// Could `v` lie exactly halfway between two shortest candidates? Only if its exact decimal
/// expansion has at most 18 significant digits (the shortest has at most 17, and a tie is the
/// one digit more that ends in 5).
fn may_tie(v: f64) -> bool {
    if v == 0.0 {
        return false;
    }
    let bits = v.to_bits();
    let biased = ((bits >> 52) & 0x7ff) as i32;
    let mut mantissa = bits & ((1u64 << 52) - 1);
    let exp = if biased == 0 {
        -1074
    } else {
        mantissa |= 1 << 52;
        biased - 1075
    };
    // v = (mantissa >> tz) * 2^(exp + tz) exactly, the first factor odd.
    let exp = exp + mantissa.trailing_zeros() as i32;
    let significant = |magnitude: i32| {
        if exp >= 0 {
            // An integer: its digits.
            magnitude + 1
        } else {
            // A fraction ending at 10^exp (2^-k has k decimal places), from the leading digit.
            magnitude + 1 - exp
        }
    };
    // 10^magnitude <= |v| < 10^(magnitude+1). The binary exponent brackets it without a
    // log10 (most of this function's cost, called on every number of the run's CSVs): for
    // 2^e2 <= |v| < 2^(e2+1), magnitude lies in [floor(e2 log10 2), floor((e2+1) log10 2)],
    // widened by one each side against the product's rounding.
    if biased != 0 {
        let e2 = f64::from(biased - 1023);
        let lo = (e2 * std::f64::consts::LOG10_2).floor() as i32 - 1;
        let hi = ((e2 + 1.0) * std::f64::consts::LOG10_2).floor() as i32 + 1;
        if significant(lo) > 18 {
            return false;
        }
        if significant(hi) <= 18 {
            return true;
        }
    }
    significant(v.abs().log10().floor() as i32) <= 18
}

/// Read rows back from `path`, checking the header and every value.
pub fn read(path: &Path) -> Result<Vec<TrajectoryRow>> {
    let mut r =
        csv::Reader::from_path(path).with_context(|| format!("opening {}", path.display()))?;
    let header = r
        .headers()
        .with_context(|| format!("reading the header of {}", path.display()))?;
    // Folders written before the force columns existed have the first 26: read them with
    // zero forces. A run of another law has the law's columns after the 30.
    let present = if header.len() == 26 {
        26
    } else {
        COLUMNS.len()
    };
    let law = header.len() == COLUMNS.len() + LAW_COLUMNS.len();
    if law {
        for (i, c) in LAW_COLUMNS.iter().enumerate() {
            let at = COLUMNS.len() + i;
            if header.get(at) != Some(*c) {
                anyhow::bail!(
                    "{}: column {} should be {c:?}, found {:?}",
                    path.display(),
                    at + 1,
                    header.get(at)
                );
            }
        }
    }
    for (i, c) in COLUMNS.iter().enumerate().take(present) {
        if header.get(i) != Some(*c) {
            anyhow::bail!(
                "{}: column {} should be {c:?}, found {:?}",
                path.display(),
                i + 1,
                header.get(i)
            );
        }
    }
    let mut rows = Vec::new();
    for (line, rec) in r.records().enumerate() {
        let rec = rec.with_context(|| format!("{}: row {}", path.display(), line + 2))?;
        let mut v = [0.0f64; 50];
        let present = if law { 50 } else { present };
        for (i, slot) in v.iter_mut().enumerate().take(present) {
            let s = rec
                .get(i)
                .with_context(|| format!("{}: row {} is short", path.display(), line + 2))?;
            *slot = s.parse().with_context(|| {
                format!(
                    "{}: row {}, column {}: {s:?} is not a number",
                    path.display(),
                    line + 2,
                    COLUMNS.iter().chain(&LAW_COLUMNS).nth(i).unwrap_or(&"?")
                )
            })?;
        }
        let p = |i: usize| Vec2::new(v[i], v[i + 1]);
        rows.push(TrajectoryRow {
            t_s: v[0],
            x_m: p(1),
            x_s: p(3),
            v_m: p(5),
            v_s: p(7),
            a_hat_m: p(9),
            a_hat_s: p(11),
            tm_s: v[13],
            ts_s: v[14],
            f_h: p(15),
            x_s_at_master: p(17),
            x_m_at_slave: p(19),
            tau_m: p(21),
            tau_s: p(23),
            f_e: p(26),
            f_m: p(28),
            law_m: law_of(&v[30..40]),
            law_s: law_of(&v[40..50]),
        });
    }
    Ok(rows)
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn ours(v: f64) -> String {
        let mut s = String::new();
        write_f64(&mut s, &mut ryu::Buffer::new(), v);
        s
    }

    #[test]
    fn floats_are_written_as_display_writes_them_at_the_edges() {
        for v in [
            0.0,
            -0.0,
            1.0,
            -1.0,
            0.1,
            0.5,
            2.5,
            1e-7,
            1.5e-300,
            f64::MIN_POSITIVE,
            5e-324,
            -5e-324,
            1e17,
            1e21,
            1e22,
            123456789012345680000.0,
            f64::MAX,
            f64::MIN,
            0.7794000000000001,
            100.0,
            1234.5,
            // The ties where Ryu and `Display` part.
            1290534776399486.25,
            940035327953769.25,
            f64::from_bits(4833020939646769657),
            f64::from_bits(4830875483537431370),
            f64::NAN,
            f64::INFINITY,
            f64::NEG_INFINITY,
        ] {
            assert_eq!(ours(v), v.to_string(), "{v:e}");
        }
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(300_000))]

        /// Any bit pattern: the same text as `Display`.
        #[test]
        fn floats_are_written_as_display_writes_them(bits in any::<u64>()) {
            let v = f64::from_bits(bits);
            prop_assert_eq!(ours(v), v.to_string());
        }

        /// Values of a run's size.
        #[test]
        fn run_sized_floats_are_written_as_display_writes_them(v in -1e4f64..1e4) {
            prop_assert_eq!(ours(v), v.to_string());
        }

        /// Values with few fraction bits for their size (where ties live).
        #[test]
        fn coarse_floats_are_written_as_display_writes_them(m in 0u64..(1 << 53), e in -60i32..80) {
            let v = m as f64 * 2f64.powi(e - 52);
            prop_assert_eq!(ours(v), v.to_string());
        }

        /// The bracket on the decimal magnitude decides as the log10 it skips would: on any bit
        /// pattern and on the coarse values where ties live.
        #[test]
        fn the_tie_test_agrees_with_its_log10_form(bits in any::<u64>(), m in 0u64..(1 << 53), e in -60i32..80) {
            for v in [f64::from_bits(bits), m as f64 * 2f64.powi(e - 52)] {
                if v.is_finite() && v != 0.0 {
                    prop_assert_eq!(may_tie(v), may_tie_by_log10(v), "{:e}", v);
                }
            }
        }
    }

    fn may_tie_by_log10(v: f64) -> bool {
        let bits = v.to_bits();
        let biased = ((bits >> 52) & 0x7ff) as i32;
        let mantissa = (bits & ((1u64 << 52) - 1)) | if biased == 0 { 0 } else { 1 << 52 };
        let exp =
            if biased == 0 { -1074 } else { biased - 1075 } + mantissa.trailing_zeros() as i32;
        let magnitude = v.abs().log10().floor() as i32;
        let significant = if exp >= 0 {
            magnitude + 1
        } else {
            magnitude + 1 - exp
        };
        significant <= 18
    }
}
