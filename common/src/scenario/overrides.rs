//! `--set KEY=VALUE`: edits of the TOML table before validation.

use super::ScenarioError;

/// Apply `KEY=VALUE`: `KEY` is a dotted path, `VALUE` a TOML value (`1.0`, `"none"`,
/// `[4.0, 4.0]`); a value that is not TOML is taken as a bare string, so `gravity=none` works.
pub fn apply_override(table: &mut toml::Table, assignment: &str) -> Result<(), ScenarioError> {
    let fail = |message: String| ScenarioError::Override {
        assignment: assignment.to_string(),
        message,
    };
    let (key, value) = assignment
        .split_once('=')
        .ok_or_else(|| fail("expected KEY=VALUE".into()))?;
    let key = key.trim();
    let value = value.trim();
    let parts: Vec<&str> = key.split('.').collect();
    if key.is_empty() || parts.iter().any(|p| p.is_empty()) {
        return Err(fail(format!("bad key {key:?}")));
    }
    let parsed: toml::Value = match toml::from_str::<toml::Table>(&format!("v = {value}")) {
        Ok(mut t) => t.remove("v").expect("the table has v"),
        Err(_) => toml::Value::String(value.to_string()),
    };
    let (last, path) = parts.split_last().expect("non-empty");
    let mut cur = table;
    for (i, p) in path.iter().enumerate() {
        let entry = cur
            .entry(p.to_string())
            .or_insert_with(|| toml::Value::Table(toml::Table::new()));
        cur = entry
            .as_table_mut()
            .ok_or_else(|| fail(format!("{} is not a table", parts[..=i].join("."))))?;
    }
    cur.insert(last.to_string(), parsed);
    Ok(())
}
