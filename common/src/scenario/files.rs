//! Scenario keys that name files (`kind = "trace-file"` delay profiles). `common` reads no
//! files: the caller hands [`resolve_files`] a function that does, and the file's data is
//! written into the scenario table in place of the reference, so the resolved scenario (and
//! its fingerprint) carries the data itself and replays anywhere.

use super::{invalid, ScenarioError};

/// Replace every `trace-file` delay profile of `table` by the data of its file, read with
/// `read(path)` (the path as written, relative to the scenario file: the caller resolves it).
pub fn resolve_files(
    table: &mut toml::Table,
    read: &mut dyn FnMut(&str) -> Result<String, String>,
) -> Result<(), ScenarioError> {
    let Some(delay) = table.get_mut("delay").and_then(|d| d.as_table_mut()) else {
        return Ok(());
    };
    for dir in ["master_to_slave", "slave_to_master"] {
        let key = format!("delay.{dir}");
        let Some(t) = delay.get_mut(dir).and_then(|d| d.as_table_mut()) else {
            continue;
        };
        if t.get("kind").and_then(|k| k.as_str()) != Some("trace-file") {
            continue;
        }
        if let Some(extra) = t
            .keys()
            .find(|k| !["kind", "file", "mode"].contains(&k.as_str()))
        {
            return Err(invalid(
                format!("{key}.{extra}"),
                "unknown key of a trace-file profile (kind, file, mode)",
            ));
        }
        let file = t
            .get("file")
            .and_then(|f| f.as_str())
            .ok_or_else(|| invalid(format!("{key}.file"), "required: the CSV file of the trace"))?
            .to_string();
        let mode = t
            .get("mode")
            .and_then(|m| m.as_str())
            .unwrap_or("interpolate");
        let per_packet = match mode {
            "interpolate" => false,
            "per-packet" => true,
            other => {
                return Err(invalid(
                    format!("{key}.mode"),
                    format!("unknown mode {other:?} (interpolate, per-packet)"),
                ))
            }
        };
        let text = read(&file)
            .map_err(|e| invalid(format!("{key}.file"), format!("cannot read {file:?}: {e}")))?;
        let rows = parse_trace_csv(&text, !per_packet)
            .map_err(|e| invalid(format!("{key}.file"), format!("{file}: {e}")))?;
        let mut new = toml::Table::new();
        if per_packet {
            // A lost sample's slot holds the delay before it (what the continuous model, which
            // knows no loss, then sees).
            let mut last = rows.iter().find_map(|r| r.1).unwrap_or(0.0);
            let mut delays = Vec::with_capacity(rows.len());
            let mut lost = Vec::new();
            for (i, r) in rows.iter().enumerate() {
                match r.1 {
                    Some(d) => {
                        last = d;
                        delays.push(toml::Value::from(d));
                    }
                    None => {
                        lost.push(toml::Value::from(i as i64));
                        delays.push(toml::Value::from(last));
                    }
                }
            }
            new.insert("kind".into(), "packet-trace".into());
            new.insert("delays_s".into(), toml::Value::Array(delays));
            if !lost.is_empty() {
                new.insert("lost".into(), toml::Value::Array(lost));
            }
        } else {
            new.insert("kind".into(), "trace".into());
            new.insert(
                "points".into(),
                toml::Value::Array(
                    rows.iter()
                        .map(|r| {
                            let d = r.1.ok_or_else(|| {
                                invalid(
                                    format!("{key}.mode"),
                                    format!("{file} records lost samples, which only mode = \"per-packet\" replays"),
                                )
                            })?;
                            Ok(toml::Value::Array(vec![r.0.into(), d.into()]))
                        })
                        .collect::<Result<Vec<_>, ScenarioError>>()?,
                ),
            );
        }
        *t = new;
    }
    Ok(())
}

/// Rows `(t_s, delay_s)` of a trace CSV: a header naming the columns (`delay_s`, and `t_s`
/// unless `need_time` is false, when `t_s` is read if present and 0 otherwise), then one row
/// per sample, `delay_s` empty or `lost` for a sample the trace records as lost; blank lines
/// and lines starting with `#` are skipped. Errors name the line.
pub fn parse_trace_csv(text: &str, need_time: bool) -> Result<Vec<(f64, Option<f64>)>, String> {
    let mut lines = text
        .lines()
        .enumerate()
        .filter(|(_, l)| !l.trim().is_empty() && !l.trim_start().starts_with('#'));
    let (_, header) = lines
        .next()
        .ok_or("empty: expected a header line with delay_s")?;
    let cols: Vec<&str> = header.split(',').map(str::trim).collect();
    let col = |name: &str| cols.iter().position(|c| *c == name);
    let d = col("delay_s").ok_or_else(|| format!("no delay_s column in the header {header:?}"))?;
    let t = col("t_s");
    if need_time && t.is_none() {
        return Err(format!(
            "no t_s column in the header {header:?} (needed to interpolate)"
        ));
    }
    let mut out = Vec::new();
    for (n, line) in lines {
        let f: Vec<&str> = line.split(',').map(str::trim).collect();
        let num = |i: usize, what: &str| -> Result<f64, String> {
            let s = f
                .get(i)
                .ok_or_else(|| format!("line {}: no {what}", n + 1))?;
            s.parse::<f64>()
                .ok()
                .filter(|v| v.is_finite())
                .ok_or_else(|| format!("line {}: {what} {s:?} is not a finite number", n + 1))
        };
        let lost = matches!(f.get(d).copied(), Some("") | Some("lost"));
        let delay = if lost { None } else { Some(num(d, "delay_s")?) };
        out.push((t.map(|i| num(i, "t_s")).transpose()?.unwrap_or(0.0), delay));
    }
    if out.is_empty() {
        return Err("no rows".into());
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn trace_files_become_inline_data() {
        let mut table: toml::Table = toml::from_str(
            "[delay.master_to_slave]\nkind = \"trace-file\"\nfile = \"a.csv\"\n[delay.slave_to_master]\nkind = \"trace-file\"\nfile = \"b.csv\"\nmode = \"per-packet\"\n",
        )
        .unwrap();
        let mut read = |f: &str| -> Result<String, String> {
            match f {
                "a.csv" => Ok("t_s,delay_s\n0,0.3\n# a note\n2.0,0.5\n".into()),
                "b.csv" => Ok("delay_s\n1.1\n1.2\nlost\n1.3\n".into()),
                _ => Err("no such file".into()),
            }
        };
        resolve_files(&mut table, &mut read).unwrap();
        let m = &table["delay"]["master_to_slave"];
        assert_eq!(m["kind"].as_str(), Some("trace"));
        assert_eq!(m["points"].as_array().unwrap().len(), 2);
        let s = &table["delay"]["slave_to_master"];
        assert_eq!(s["kind"].as_str(), Some("packet-trace"));
        assert_eq!(s["delays_s"][1].as_float(), Some(1.2));
        // The lost sample keeps the delay before it, and is listed.
        assert_eq!(s["delays_s"][2].as_float(), Some(1.2));
        assert_eq!(s["lost"][0].as_integer(), Some(2));
    }

    #[test]
    fn bad_trace_files_name_the_line() {
        assert!(parse_trace_csv("delay_s\n0.1\n", true)
            .unwrap_err()
            .contains("t_s"));
        assert!(parse_trace_csv("t_s,delay_s\n0,abc\n", true)
            .unwrap_err()
            .contains("line 2"));
        assert!(parse_trace_csv("t_s,delay_s\n", true)
            .unwrap_err()
            .contains("no rows"));
        let mut table: toml::Table =
            toml::from_str("[delay.master_to_slave]\nkind = \"trace-file\"\nfile = \"x.csv\"\n")
                .unwrap();
        let e = resolve_files(&mut table, &mut |_| Err("not found".into())).unwrap_err();
        assert!(
            e.to_string().starts_with("delay.master_to_slave.file:"),
            "{e}"
        );
    }
}
