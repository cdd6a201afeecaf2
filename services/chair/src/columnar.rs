//! Results as Apache Parquet beside their CSV (issue 27): `ticks.parquet`
//! beside every `ticks*.csv`, `trial.parquet` beside `trial.csv`, the same
//! columns and values (the CSV's text reads back to the Parquet's bits), so
//! any analysis tool (pyarrow, DuckDB, pandas, Spark) reads a run or a
//! trial without parsing text. Snappy-compressed; a run's ticks in one row
//! group (a few thousand ticks), a trial's rows in groups of 8192 runs
//! written as they come (`trial::rows`). Their schema in the docs: `schema` (`chair schema`, docs/DATA.md).

use anyhow::{Context, Result};
use arrow_array::RecordBatch;
use arrow_schema::{DataType, Field, FieldRef, Schema};
use parquet::arrow::ArrowWriter;
use parquet::basic::Compression;
use parquet::file::properties::WriterProperties;
use serde_arrow::schema::{SchemaLike, TracingOptions};
use sim::TickRecord;
use std::path::Path;

/// The columns of `ticks.parquet`: [`TickRecord`]'s fields, in order.
pub fn ticks_fields() -> Result<Vec<FieldRef>> {
    Vec::<FieldRef>::from_type::<TickRecord>(TracingOptions::default())
        .context("the tick record's Arrow schema")
}

/// One run's ticks as one Arrow batch.
pub fn ticks_batch(records: &[TickRecord]) -> Result<RecordBatch> {
    serde_arrow::to_record_batch(&ticks_fields()?, &records).context("the ticks as Arrow columns")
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

/// How every Parquet file is written: Snappy-compressed, in row groups
/// of at most `row_group` rows (`None`: the library's default, 1 Mi).
pub fn properties(row_group: Option<usize>) -> WriterProperties {
    let b = WriterProperties::builder().set_compression(Compression::SNAPPY);
    match row_group {
        Some(n) => b.set_max_row_group_row_count(Some(n)),
        None => b,
    }
    .build()
}

/// Write `batch` to `path` as Parquet, whole (`whole::write_whole`).
pub fn write(path: &Path, batch: &RecordBatch) -> Result<()> {
    let mut w = ArrowWriter::try_new(Vec::new(), batch.schema(), Some(properties(None)))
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
