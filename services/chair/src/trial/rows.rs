//! A trial's rows on their way to disk, one at a time: `trial.csv` and
//! `trial.parquet` written as the rows arrive (Parquet in row groups of
//! `ROW_GROUP` runs), each through `NAME.partial` renamed into place once
//! whole; and the Parquet file's columns read back one at a time, in
//! batches, for the spreads and the figure. Nothing here holds more than a
//! row group of the trial, whatever its number of people (issue 39).

use anyhow::{Context, Result};
use arrow_array::{Array, ArrayRef, Float64Array, RecordBatch, UInt64Array};
use parquet::arrow::ArrowWriter;
use parquet::arrow::ProjectionMask;
use parquet::arrow::arrow_reader::ParquetRecordBatchReaderBuilder;
use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};
use std::sync::Arc;

/// Runs per Parquet row group (and per batch read back): 8192 rows of a
/// three-mode trial's 119 columns are 8 MB unencoded.
pub const ROW_GROUP: usize = 8192;

/// `trial.csv` and `trial.parquet` being written.
pub struct RowSink {
    csv_path: PathBuf,
    parquet_path: PathBuf,
    csv: csv::Writer<BufWriter<File>>,
    parquet: ArrowWriter<BufWriter<File>>,
    schema: Arc<arrow_schema::Schema>,
    /// The row group being gathered: run indices and each value column.
    runs: Vec<u64>,
    columns: Vec<Vec<f64>>,
}

impl RowSink {
    /// Start both files at `csv_path` (the Parquet beside it) with
    /// trial.csv's `header`.
    pub fn create(csv_path: &Path, header: &[String]) -> Result<Self> {
        let parquet_path = csv_path.with_extension("parquet");
        let open = |p: &Path| -> Result<BufWriter<File>> {
            let tmp = crate::whole::partial(p);
            Ok(BufWriter::new(
                File::create(&tmp).with_context(|| format!("creating {}", tmp.display()))?,
            ))
        };
        let mut csv = csv::Writer::from_writer(open(csv_path)?);
        csv.write_record(header)?;
        let schema = Arc::new(crate::columnar::trial_schema(header));
        let props = crate::columnar::properties(Some(ROW_GROUP));
        let parquet = ArrowWriter::try_new(open(&parquet_path)?, schema.clone(), Some(props))
            .context("starting the Parquet writer")?;
        Ok(Self {
            csv_path: csv_path.to_path_buf(),
            parquet_path,
            csv,
            parquet,
            schema,
            runs: Vec::with_capacity(ROW_GROUP),
            columns: vec![Vec::with_capacity(ROW_GROUP); header.len().saturating_sub(1)],
        })
    }

    /// One run's row: its CSV text (`cells`, the index first) and its
    /// values after the index, in the header's order.
    pub fn push(&mut self, run: u64, cells: &[String], values: &[f64]) -> Result<()> {
        self.csv.write_record(cells)?;
        self.runs.push(run);
        for (column, v) in self.columns.iter_mut().zip(values) {
            column.push(*v);
        }
        if self.runs.len() >= ROW_GROUP {
            self.flush_group()?;
        }
        Ok(())
    }

    fn flush_group(&mut self) -> Result<()> {
        if self.runs.is_empty() {
            return Ok(());
        }
        let mut arrays: Vec<ArrayRef> =
            vec![Arc::new(UInt64Array::from(std::mem::take(&mut self.runs)))];
        for column in &mut self.columns {
            arrays.push(Arc::new(Float64Array::from(std::mem::take(column))));
        }
        let batch = RecordBatch::try_new(self.schema.clone(), arrays)
            .context("the trial's rows as Arrow columns")?;
        self.parquet
            .write(&batch)
            .with_context(|| format!("encoding {}", self.parquet_path.display()))?;
        self.parquet.flush().context("a Parquet row group")?;
        Ok(())
    }

    /// Finish both files and rename them into place.
    pub fn finish(mut self) -> Result<()> {
        self.flush_group()?;
        let parquet = self
            .parquet
            .into_inner()
            .with_context(|| format!("finishing {}", self.parquet_path.display()))?;
        let csv = self
            .csv
            .into_inner()
            .map_err(|e| anyhow::anyhow!("{}: {}", self.csv_path.display(), e.error()))?;
        for (w, path) in [(parquet, &self.parquet_path), (csv, &self.csv_path)] {
            let file = w
                .into_inner()
                .map_err(|e| anyhow::anyhow!("{}: {}", path.display(), e.error()))?;
            file.sync_all()
                .with_context(|| format!("writing {}", path.display()))?;
            std::fs::rename(crate::whole::partial(path), path)
                .with_context(|| format!("renaming to {}", path.display()))?;
        }
        Ok(())
    }

    /// Remove what a failed trial left half written.
    pub fn abandon(self) {
        let (csv, parquet) = (
            crate::whole::partial(&self.csv_path),
            crate::whole::partial(&self.parquet_path),
        );
        drop(self);
        let _ = std::fs::remove_file(csv);
        let _ = std::fs::remove_file(parquet);
    }
}

/// A source of a trial's columns: feeds every run's value of the column
/// named once a call (`read_column` of a `trial.parquet`).
pub type Columns<'a> = dyn FnMut(&str, &mut dyn FnMut(f64)) -> Result<()> + 'a;

/// Feed every value of `trial.parquet`'s column `name` (a figure's or an
/// input's, f64) to `feed`, a row group at a time.
pub fn read_column(path: &Path, name: &str, feed: &mut dyn FnMut(f64)) -> Result<()> {
    let file = File::open(path).with_context(|| format!("reading {}", path.display()))?;
    let builder = ParquetRecordBatchReaderBuilder::try_new(file)
        .with_context(|| format!("reading {}", path.display()))?;
    let index = builder
        .schema()
        .index_of(name)
        .with_context(|| format!("{}: no column {name}", path.display()))?;
    let mask = ProjectionMask::roots(builder.parquet_schema(), [index]);
    let reader = builder
        .with_projection(mask)
        .with_batch_size(ROW_GROUP)
        .build()
        .with_context(|| format!("reading {}", path.display()))?;
    for batch in reader {
        let batch = batch.with_context(|| format!("reading {}", path.display()))?;
        let values = batch
            .column(0)
            .as_any()
            .downcast_ref::<Float64Array>()
            .with_context(|| format!("{}: {name} is not f64", path.display()))?;
        if values.null_count() > 0 {
            anyhow::bail!("{}: {name} has missing values", path.display());
        }
        values.values().iter().for_each(|v| feed(*v));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn header(names: &[&str]) -> Vec<String> {
        names.iter().map(|s| s.to_string()).collect()
    }

    fn write(path: &Path, header: &[String], rows: &[(u64, Vec<f64>)]) {
        let mut sink = RowSink::create(path, header).unwrap();
        for (run, values) in rows {
            let mut cells = vec![run.to_string()];
            cells.extend(values.iter().map(|v| format!("{v}")));
            sink.push(*run, &cells, values).unwrap();
        }
        sink.finish().unwrap();
    }

    fn column(path: &Path, name: &str) -> Vec<f64> {
        let mut v = Vec::new();
        read_column(path, name, &mut |x| v.push(x)).unwrap();
        v
    }

    #[test]
    fn a_trial_written_as_parquet_reads_back_the_same_bits() {
        let h = header(&["run", "mass_kg", "adaptive_tipped"]);
        let rows = vec![
            (0, vec![81.25, 0.0]),
            (1, vec![f64::NAN, 1.0]),
            (2, vec![0.1 + 0.2, -0.0]),
        ];
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("trial.csv");
        write(&path, &h, &rows);
        let parquet = dir.path().join("trial.parquet");
        let bits = |v: Vec<f64>| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
        assert_eq!(
            bits(column(&parquet, "mass_kg")),
            bits(rows.iter().map(|(_, v)| v[0]).collect())
        );
        assert_eq!(
            std::fs::read_to_string(&path).unwrap(),
            "run,mass_kg,adaptive_tipped\n0,81.25,0\n1,NaN,1\n2,0.30000000000000004,-0\n"
        );
        assert!(!dir.path().join("trial.parquet.partial").exists());
        assert!(!dir.path().join("trial.csv.partial").exists());
        assert!(read_column(&parquet, "nothing_m", &mut |_| {}).is_err());
    }

    #[test]
    fn rows_past_a_row_group_read_back_in_order_and_the_same_rows_give_the_same_bytes() {
        let h = header(&["run", "x_m"]);
        let rows: Vec<(u64, Vec<f64>)> = (0..2 * ROW_GROUP as u64 + 5)
            .map(|i| (i, vec![i as f64 * 0.5]))
            .collect();
        let dir = tempfile::tempdir().unwrap();
        let (a, b) = (dir.path().join("a.csv"), dir.path().join("b.csv"));
        write(&a, &h, &rows);
        write(&b, &h, &rows);
        let (pa, pb) = (a.with_extension("parquet"), b.with_extension("parquet"));
        assert_eq!(std::fs::read(&pa).unwrap(), std::fs::read(&pb).unwrap());
        let back = column(&pa, "x_m");
        assert_eq!(back, rows.iter().map(|(_, v)| v[0]).collect::<Vec<_>>());
    }

    #[test]
    fn an_abandoned_trial_leaves_no_file() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("trial.csv");
        let mut sink = RowSink::create(&path, &header(&["run", "x_m"])).unwrap();
        sink.push(0, &["0".into(), "1".into()], &[1.0]).unwrap();
        sink.abandon();
        assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 0);
    }
}
