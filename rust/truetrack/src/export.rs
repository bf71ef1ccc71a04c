//! `truetrack export LOG --csv DIR | --json DIR | --parquet DIR`: every
//! message of a log, decoded by its fingerprint, one file per channel, for
//! pandas, polars, DuckDB or MATLAB. CSV columns are `log_time_us` and the
//! message's fields, arrays flattened as `field_0`, `field_1`, ...; JSON is
//! an array of objects; Parquet has the CSV's columns, typed (integers as
//! Int64, reals as Float64, booleans, strings), plus `log_time`, the log's
//! timestamp as a UTC timestamp in microseconds. Messages of unknown types
//! are counted and skipped.

use std::collections::BTreeMap;
use std::io::Write;
use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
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
    /// One Parquet file per channel, typed columns (snappy-compressed).
    Parquet,
}

impl Format {
    fn extension(self) -> &'static str {
        match self {
            Format::Csv => "csv",
            Format::Json => "json",
            Format::Parquet => "parquet",
        }
    }
}

/// A column's values, typed by the first message's field.
enum Column {
    Int(arrow_array::builder::Int64Builder),
    Real(arrow_array::builder::Float64Builder),
    Bool(arrow_array::builder::BooleanBuilder),
    Text(arrow_array::builder::StringBuilder),
}

impl Column {
    fn for_value(v: &Value, rows: usize) -> Column {
        use arrow_array::builder::*;
        match v {
            Value::Number(n) if n.is_i64() || n.is_u64() => {
                Column::Int(Int64Builder::with_capacity(rows))
            }
            Value::Number(_) => Column::Real(Float64Builder::with_capacity(rows)),
            Value::Bool(_) => Column::Bool(BooleanBuilder::with_capacity(rows)),
            _ => Column::Text(StringBuilder::with_capacity(rows, rows * 8)),
        }
    }

    fn push(&mut self, v: &Value) -> Result<()> {
        let bad = || anyhow::anyhow!("a field changed type between messages: {v}");
        match self {
            Column::Int(b) => b.append_value(v.as_i64().ok_or_else(bad)?),
            Column::Real(b) => b.append_value(v.as_f64().ok_or_else(bad)?),
            Column::Bool(b) => b.append_value(v.as_bool().ok_or_else(bad)?),
            Column::Text(b) => match v {
                Value::String(s) => b.append_value(s),
                other => b.append_value(other.to_string()),
            },
        }
        Ok(())
    }

    fn finish(self) -> (arrow_schema::DataType, arrow_array::ArrayRef) {
        use arrow_schema::DataType;
        use std::sync::Arc;
        match self {
            Column::Int(mut b) => (DataType::Int64, Arc::new(b.finish())),
            Column::Real(mut b) => (DataType::Float64, Arc::new(b.finish())),
            Column::Bool(mut b) => (DataType::Boolean, Arc::new(b.finish())),
            Column::Text(mut b) => (DataType::Utf8, Arc::new(b.finish())),
        }
    }
}

/// One channel's messages as a Parquet file: `log_time` (UTC timestamp,
/// µs), `log_time_us`, and the flattened fields.
fn write_parquet(path: &Path, msgs: &[(i64, Value)]) -> Result<()> {
    use arrow_array::{ArrayRef, Int64Array, RecordBatch, TimestampMicrosecondArray};
    use arrow_schema::{DataType, Field, Schema, TimeUnit};
    use std::sync::Arc;
    let mut names = Vec::new();
    let mut cols: Vec<Column> = Vec::new();
    for (i, (_, v)) in msgs.iter().enumerate() {
        let mut flat = Vec::new();
        flatten("", v, &mut flat);
        if i == 0 {
            for (k, x) in &flat {
                names.push(k.clone());
                cols.push(Column::for_value(x, msgs.len()));
            }
        }
        if flat.len() != cols.len() {
            anyhow::bail!(
                "message {i} has {} fields, the first {}",
                flat.len(),
                cols.len()
            );
        }
        for (c, (_, x)) in cols.iter_mut().zip(&flat) {
            c.push(x)?;
        }
    }
    let times: Vec<i64> = msgs.iter().map(|(t, _)| *t).collect();
    let mut fields = vec![
        Field::new(
            "log_time",
            DataType::Timestamp(TimeUnit::Microsecond, Some("UTC".into())),
            false,
        ),
        Field::new("log_time_us", DataType::Int64, false),
    ];
    let mut arrays: Vec<ArrayRef> = vec![
        Arc::new(TimestampMicrosecondArray::from(times.clone()).with_timezone("UTC")),
        Arc::new(Int64Array::from(times)),
    ];
    for (name, col) in names.into_iter().zip(cols) {
        let (ty, arr) = col.finish();
        fields.push(Field::new(name, ty, false));
        arrays.push(arr);
    }
    let schema = Arc::new(Schema::new(fields));
    let batch = RecordBatch::try_new(schema.clone(), arrays)?;
    let file =
        std::fs::File::create(path).with_context(|| format!("writing {}", path.display()))?;
    let props = parquet::file::properties::WriterProperties::builder()
        .set_compression(parquet::basic::Compression::SNAPPY)
        .build();
    let mut w = parquet::arrow::ArrowWriter::try_new(file, schema, Some(props))?;
    w.write(&batch)?;
    w.close()?;
    Ok(())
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
    for ev in crate::logs::events(log)? {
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
        let path = dir.join(format!("{safe}.{}", format.extension()));
        if format == Format::Parquet {
            write_parquet(&path, &msgs)?;
            stats.files.push(path);
            continue;
        }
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
            Format::Parquet => unreachable!("written above"),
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
