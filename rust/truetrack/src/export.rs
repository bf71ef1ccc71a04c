//! `truetrack export LOG --csv DIR | --json DIR`: every message of a log,
//! decoded by its fingerprint, one file per channel, for pandas or MATLAB.
//! CSV columns are `log_time_us` and the message's fields, arrays
//! flattened as `field_0`, `field_1`, ...; JSON is an array of objects.
//! Messages of unknown types are counted and skipped.

use std::collections::BTreeMap;
use std::io::Write;
use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
use lcm::{EventLog, Mode};
use serde_json::Value;
use truetrack_msgs::AnyMessage;

/// A progress bar on a terminal, nothing otherwise.
pub fn progress(total_bytes: u64, what: &str) -> indicatif::ProgressBar {
    use std::io::IsTerminal;
    if !std::io::stderr().is_terminal() {
        return indicatif::ProgressBar::hidden();
    }
    let pb = indicatif::ProgressBar::new(total_bytes);
    pb.set_style(
        indicatif::ProgressStyle::with_template("{msg} [{bar:40}] {bytes}/{total_bytes} {eta}")
            .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
    );
    pb.set_message(what.to_string());
    pb
}

/// Flatten a message into (column, value) pairs.
fn flatten(prefix: &str, v: &Value, out: &mut Vec<(String, Value)>) {
    match v {
        Value::Object(m) => {
            for (k, x) in m {
                let key = if prefix.is_empty() {
                    k.clone()
                } else {
                    format!("{prefix}_{k}")
                };
                flatten(&key, x, out);
            }
        }
        Value::Array(a) => {
            for (i, x) in a.iter().enumerate() {
                flatten(&format!("{prefix}_{i}"), x, out);
            }
        }
        _ => out.push((prefix.to_string(), v.clone())),
    }
}

fn csv_cell(v: &Value) -> String {
    match v {
        Value::String(s) if s.contains([',', '"', '\n']) => {
            format!("\"{}\"", s.replace('"', "\"\""))
        }
        Value::String(s) => s.clone(),
        other => other.to_string(),
    }
}

/// Output format.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Format {
    /// One CSV file per channel.
    Csv,
    /// One JSON file (an array) per channel.
    Json,
}

/// What an export wrote.
#[derive(Debug, Default)]
pub struct ExportStats {
    /// Messages written per channel.
    pub per_channel: BTreeMap<String, u64>,
    /// Messages skipped (unknown type or undecodable).
    pub skipped: u64,
    /// Files written.
    pub files: Vec<PathBuf>,
}

/// Export `log` into `dir`.
pub fn export(log: &Path, dir: &Path, format: Format) -> Result<ExportStats> {
    std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    let size = std::fs::metadata(log)
        .with_context(|| format!("reading {}", log.display()))?
        .len();
    let pb = progress(size, "export");
    let mut rows: BTreeMap<String, Vec<(i64, Value)>> = BTreeMap::new();
    let mut stats = ExportStats::default();
    let mut read = 0u64;
    for ev in EventLog::open(log, Mode::Read)? {
        read += (ev.data.len() + ev.channel.len() + 28) as u64;
        if stats.skipped % 4096 == 0 {
            pb.set_position(read);
        }
        match AnyMessage::decode(&ev.data) {
            Ok(Some(m)) => rows
                .entry(ev.channel)
                .or_default()
                .push((ev.timestamp, serde_json::to_value(&m)?)),
            _ => stats.skipped += 1,
        }
    }
    pb.finish_and_clear();
    for (channel, msgs) in rows {
        stats.per_channel.insert(channel.clone(), msgs.len() as u64);
        let safe: String = channel
            .chars()
            .map(|c| {
                if c.is_ascii_alphanumeric() || c == '_' || c == '-' {
                    c
                } else {
                    '_'
                }
            })
            .collect();
        let path = dir.join(format!(
            "{safe}.{}",
            if format == Format::Csv { "csv" } else { "json" }
        ));
        let mut w = std::io::BufWriter::new(
            std::fs::File::create(&path).with_context(|| format!("writing {}", path.display()))?,
        );
        match format {
            Format::Csv => {
                for (i, (t, v)) in msgs.iter().enumerate() {
                    let mut cols = Vec::new();
                    flatten("", v, &mut cols);
                    if i == 0 {
                        let header: Vec<&str> = cols.iter().map(|(k, _)| k.as_str()).collect();
                        writeln!(w, "log_time_us,{}", header.join(","))?;
                    }
                    let cells: Vec<String> = cols.iter().map(|(_, x)| csv_cell(x)).collect();
                    writeln!(w, "{t},{}", cells.join(","))?;
                }
            }
            Format::Json => {
                let arr: Vec<Value> = msgs
                    .into_iter()
                    .map(|(t, mut v)| {
                        if let Value::Object(m) = &mut v {
                            m.insert("log_time_us".into(), Value::from(t));
                        }
                        v
                    })
                    .collect();
                serde_json::to_writer(&mut w, &arr)?;
            }
        }
        w.flush()?;
        stats.files.push(path);
    }
    Ok(stats)
}
