//! `truetrack export --parquet` against `--csv` on the golden log: the
//! same channels, the same rows in the same order, the same columns (and
//! `log_time`, a UTC timestamp equal to `log_time_us`), every value equal,
//! integers typed Int64 and reals Float64, read back with the parquet
//! crate's Arrow reader.

use std::collections::BTreeMap;
use std::path::Path;
use std::process::Command;

use arrow_array::{Array, Float64Array, Int64Array, TimestampMicrosecondArray};
use arrow_schema::{DataType, TimeUnit};
use parquet::arrow::arrow_reader::ParquetRecordBatchReaderBuilder;

const GOLDEN: &str = concat!(
    env!("CARGO_MANIFEST_DIR"),
    "/../../tests/golden/trapezoid-realistic.lcmlog"
);

fn export(flag: &str, dir: &Path) {
    let out = Command::new(env!("CARGO_BIN_EXE_truetrack"))
        .args(["export", GOLDEN, flag])
        .arg(dir)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
}

/// Header and rows of a CSV export (no quoted cells in these types).
fn read_csv(path: &Path) -> (Vec<String>, Vec<Vec<String>>) {
    let text = std::fs::read_to_string(path).unwrap();
    let mut lines = text.lines();
    let header = lines
        .next()
        .unwrap()
        .split(',')
        .map(str::to_string)
        .collect();
    let rows = lines
        .map(|l| l.split(',').map(str::to_string).collect())
        .collect();
    (header, rows)
}

#[test]
fn parquet_holds_what_csv_holds_typed() {
    let base = std::env::temp_dir().join(format!("tt-parquet-{}", std::process::id()));
    let (csv, pq) = (base.join("csv"), base.join("parquet"));
    export("--csv", &csv);
    export("--parquet", &pq);
    let names = |d: &Path, ext: &str| -> Vec<String> {
        let mut v: Vec<String> = std::fs::read_dir(d)
            .unwrap()
            .map(|e| e.unwrap().path())
            .filter(|p| p.extension().is_some_and(|e| e == ext))
            .map(|p| p.file_stem().unwrap().to_string_lossy().into_owned())
            .collect();
        v.sort();
        v
    };
    let channels = names(&csv, "csv");
    assert_eq!(channels, names(&pq, "parquet"));
    assert!(channels.len() >= 6, "{channels:?}");
    let mut checked: BTreeMap<&str, usize> = BTreeMap::new();
    for ch in &channels {
        let (header, rows) = read_csv(&csv.join(format!("{ch}.csv")));
        let file = std::fs::File::open(pq.join(format!("{ch}.parquet"))).unwrap();
        let reader = ParquetRecordBatchReaderBuilder::try_new(file)
            .unwrap()
            .build()
            .unwrap();
        let batches: Vec<_> = reader.map(Result::unwrap).collect();
        let n: usize = batches.iter().map(|b| b.num_rows()).sum();
        assert_eq!(n, rows.len(), "{ch}: rows");
        let schema = batches[0].schema();
        let cols: Vec<&str> = schema.fields().iter().map(|f| f.name().as_str()).collect();
        assert_eq!(cols[0], "log_time", "{ch}");
        assert_eq!(&cols[1..], header.as_slice(), "{ch}: columns");
        assert_eq!(
            schema.field(0).data_type(),
            &DataType::Timestamp(TimeUnit::Microsecond, Some("UTC".into()))
        );
        let mut row0 = 0;
        for b in &batches {
            let t = b
                .column(0)
                .as_any()
                .downcast_ref::<TimestampMicrosecondArray>()
                .unwrap();
            for (j, name) in header.iter().enumerate() {
                let col = b.column(j + 1);
                for r in 0..b.num_rows() {
                    let want = &rows[row0 + r][j];
                    match col.data_type() {
                        DataType::Int64 => {
                            let v = col.as_any().downcast_ref::<Int64Array>().unwrap().value(r);
                            assert_eq!(v.to_string(), *want, "{ch}.{name} row {}", row0 + r);
                        }
                        DataType::Float64 => {
                            let v = col
                                .as_any()
                                .downcast_ref::<Float64Array>()
                                .unwrap()
                                .value(r);
                            let w: f64 = want.parse().unwrap();
                            assert_eq!(v.to_bits(), w.to_bits(), "{ch}.{name} row {}", row0 + r);
                        }
                        other => panic!("{ch}.{name}: unexpected type {other}"),
                    }
                    if j == 0 {
                        assert_eq!(t.value(r).to_string(), *want, "log_time");
                    }
                }
                *checked.entry("values").or_default() += b.num_rows();
            }
            row0 += b.num_rows();
        }
        // The fields' types: times are integers, angles reals.
        let ty = |name: &str| {
            schema
                .field_with_name(name)
                .ok()
                .map(|f| f.data_type().clone())
        };
        assert_eq!(ty("utime"), Some(DataType::Int64), "{ch}: utime");
        if ch == "ROVER_IMU" {
            assert_eq!(ty("roll"), Some(DataType::Float64));
        }
    }
    println!(
        "{} values compared over {} channels",
        checked["values"],
        channels.len()
    );
    std::fs::remove_dir_all(&base).unwrap();
}
