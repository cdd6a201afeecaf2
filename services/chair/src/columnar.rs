//! Results as Apache Parquet beside their CSV (issue 27): `ticks.parquet`
//! beside every `ticks*.csv`, `trial.parquet` beside `trial.csv`, the same
//! columns and values (the CSV's text reads back to the Parquet's bits), so
//! any analysis tool (pyarrow, DuckDB, pandas, Spark) reads a run or a
//! trial without parsing text. Snappy-compressed, one row group per file
//! (a run is a few thousand ticks, a trial of 10^5 people a few tens of
//! MB). Their schema in the docs: `schema` (`chair schema`, docs/DATA.md).

use anyhow::{Context, Result};
use arrow_array::{ArrayRef, Float64Array, RecordBatch, UInt64Array};
use arrow_schema::{DataType, Field, FieldRef, Schema};
use parquet::arrow::ArrowWriter;
use parquet::basic::Compression;
use parquet::file::properties::WriterProperties;
use serde_arrow::schema::{SchemaLike, TracingOptions};
use sim::TickRecord;
use std::path::Path;
use std::sync::Arc;

/// The columns of `ticks.parquet`: [`TickRecord`]'s fields, in order.
pub fn ticks_fields() -> Result<Vec<FieldRef>> {
    Vec::<FieldRef>::from_type::<TickRecord>(TracingOptions::default())
        .context("the tick record's Arrow schema")
}

/// One run's ticks as one Arrow batch.
pub fn ticks_batch(records: &[TickRecord]) -> Result<RecordBatch> {
    serde_arrow::to_record_batch(&ticks_fields()?, &records).context("the ticks as Arrow columns")
}

/// A trial's rows: the run's index, then every sampled input and every
/// mode's figures (`header[1..]`), all `f64`.
pub fn trial_batch(header: &[String], rows: &[(u64, Vec<f64>)]) -> Result<RecordBatch> {
    let schema = Arc::new(trial_schema(header));
    let mut columns: Vec<ArrayRef> = vec![Arc::new(UInt64Array::from_iter_values(
        rows.iter().map(|(run, _)| *run),
    ))];
    for c in 0..header.len().saturating_sub(1) {
        columns.push(Arc::new(Float64Array::from_iter_values(
            rows.iter().map(|(_, values)| values[c]),
        )));
    }
    RecordBatch::try_new(schema, columns).context("the trial's rows as Arrow columns")
}

/// `trial.parquet`'s schema for `trial.csv`'s header.
pub fn trial_schema(header: &[String]) -> Schema {
    Schema::new(
        header
            .iter()
            .enumerate()
            .map(|(i, name)| {
                let kind = if i == 0 {
                    DataType::UInt64
                } else {
                    DataType::Float64
                };
                Field::new(name, kind, false)
            })
            .collect::<Vec<_>>(),
    )
}

/// Write `batch` to `path` as Parquet, whole (`whole::write_whole`).
pub fn write(path: &Path, batch: &RecordBatch) -> Result<()> {
    let props = WriterProperties::builder()
        .set_compression(Compression::SNAPPY)
        .build();
    let mut w = ArrowWriter::try_new(Vec::new(), batch.schema(), Some(props))
        .context("starting the Parquet writer")?;
    w.write(batch)
        .with_context(|| format!("encoding {}", path.display()))?;
    let bytes = w
        .into_inner()
        .with_context(|| format!("finishing {}", path.display()))?;
    crate::whole::write_whole(path, &bytes)
}

/// A column's unit, read off its name's suffix (the project's naming rule).
pub fn unit(name: &str) -> &'static str {
    const SUFFIXES: [(&str, &str); 14] = [
        ("_nm_s", "N m s"),
        ("_nspm", "N s/m"),
        ("_mps2", "m/s^2"),
        ("_mps", "m/s"),
        ("_deg", "degree"),
        ("_nm", "N m"),
        ("_kg", "kg"),
        ("_hz", "Hz"),
        ("_pct", "%"),
        ("_counts", "encoder counts"),
        ("_n", "N"),
        ("_m", "m"),
        ("_s", "s"),
        ("_mu", "1"),
    ];
    SUFFIXES
        .iter()
        .find(|(suffix, _)| name.ends_with(suffix))
        .map_or("", |(_, unit)| unit)
}

#[cfg(test)]
mod tests {
    use super::*;
    use parquet::arrow::arrow_reader::ParquetRecordBatchReaderBuilder;

    fn read(path: &Path) -> RecordBatch {
        let file = std::fs::File::open(path).unwrap();
        let reader = ParquetRecordBatchReaderBuilder::try_new(file)
            .unwrap()
            .build()
            .unwrap();
        let mut batches: Vec<RecordBatch> = reader.map(|b| b.unwrap()).collect();
        assert_eq!(batches.len(), 1, "one row group, one batch");
        batches.remove(0)
    }

    #[test]
    fn a_trial_written_as_parquet_reads_back_the_same_bits() {
        let header: Vec<String> = ["run", "mass_kg", "adaptive_tipped"]
            .iter()
            .map(|s| s.to_string())
            .collect();
        let rows = vec![
            (0, vec![81.25, 0.0]),
            (1, vec![f64::NAN, 1.0]),
            (2, vec![0.1 + 0.2, -0.0]),
        ];
        let batch = trial_batch(&header, &rows).unwrap();
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("trial.parquet");
        write(&path, &batch).unwrap();
        let back = read(&path);
        assert_eq!(back.schema(), batch.schema());
        let mass = back
            .column(1)
            .as_any()
            .downcast_ref::<Float64Array>()
            .unwrap();
        let bits: Vec<u64> = mass.values().iter().map(|v| v.to_bits()).collect();
        let want: Vec<u64> = rows.iter().map(|(_, v)| v[0].to_bits()).collect();
        assert_eq!(bits, want);
        assert!(!dir.path().join("trial.parquet.partial").exists());
    }

    #[test]
    fn the_same_rows_give_the_same_file_bytes() {
        let header: Vec<String> = ["run", "x_m"].iter().map(|s| s.to_string()).collect();
        let rows = vec![(0, vec![1.5]), (1, vec![2.5])];
        let dir = tempfile::tempdir().unwrap();
        let (a, b) = (dir.path().join("a.parquet"), dir.path().join("b.parquet"));
        write(&a, &trial_batch(&header, &rows).unwrap()).unwrap();
        write(&b, &trial_batch(&header, &rows).unwrap()).unwrap();
        assert_eq!(std::fs::read(&a).unwrap(), std::fs::read(&b).unwrap());
    }

    #[test]
    fn every_tick_column_is_typed_as_its_rust_field() {
        let fields = ticks_fields().unwrap();
        let kind = |name: &str| {
            fields
                .iter()
                .find(|f| f.name() == name)
                .unwrap_or_else(|| panic!("no column {name}"))
                .data_type()
                .clone()
        };
        assert_eq!(kind("tick"), DataType::UInt64);
        assert_eq!(kind("v_mps"), DataType::Float64);
        assert_eq!(kind("encoder_left_counts"), DataType::Int32);
        assert_eq!(kind("estimate_flags"), DataType::UInt32);
        assert_eq!(kind("cmd_brake"), DataType::UInt8);
        assert!(fields.iter().all(|f| !f.is_nullable()));
    }

    #[test]
    fn units_come_from_the_names_suffix() {
        assert_eq!(unit("v_mps"), "m/s");
        assert_eq!(unit("a_mps2"), "m/s^2");
        assert_eq!(unit("tip_given_up_nm_s"), "N m s");
        assert_eq!(unit("caster_load_n"), "N");
        assert_eq!(unit("tau_h_left_nm"), "N m");
        assert_eq!(unit("x_m"), "m");
        assert_eq!(unit("hands_on"), "");
    }
}
