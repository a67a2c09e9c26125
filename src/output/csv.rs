//! Numeric CSV tables: a header line of column names (units in the name, e.g. `time_s`), then one line
//! of numbers per row.
//!
//! Numbers are written in Rust's shortest form that parses back to the same `f64` (hence also to the
//! same `f32` for values that came from `f32`); plain notation for magnitudes in [1e-3, 1e7), exponent
//! notation otherwise, so that neither tiny nor huge values turn into long strings of zeros.

use std::fmt::Write as _;
use std::io;
use std::path::{Path, PathBuf};

use super::atomic::write_atomic;

/// A CSV file that grows by one row per output interval.
///
/// The rows are kept in memory (already formatted) and [`flush`](Self::flush) rewrites the whole file
/// atomically, so the file on disk is always a complete table. Each flush costs a write of the whole file:
/// call it at output intervals, not every time step. Dropping the value does not flush.
#[derive(Debug)]
pub struct TimeSeriesCsv {
    path: PathBuf,
    column_count: usize,
    text: String,
}

impl TimeSeriesCsv {
    /// Starts a table with `rows` (those a resumed run keeps; none for a new one) and writes the
    /// file immediately, so that a bad path or column name fails at setup rather than at the first
    /// output, and the kept rows are never missing from the file.
    pub fn create(path: impl Into<PathBuf>, header: &[&str], rows: &[Vec<f64>]) -> io::Result<Self> {
        let path = path.into();
        let text = header_line(&path, header)?;
        let mut series = Self { path, column_count: header.len(), text };
        for row in rows {
            series.push_row(row)?;
        }
        series.flush()?;
        Ok(series)
    }

    /// Appends a row in memory; it reaches the file at the next [`flush`](Self::flush).
    ///
    /// A row whose length differs from the header is rejected and not appended.
    pub fn push_row(&mut self, row: &[f64]) -> io::Result<()> {
        check_row_length(&self.path, self.column_count, row)?;
        push_row_line(&mut self.text, row);
        Ok(())
    }

    /// Rewrites the file with the header and all rows pushed so far.
    pub fn flush(&self) -> io::Result<()> {
        write_atomic(&self.path, self.text.as_bytes())
    }

    pub fn path(&self) -> &Path {
        &self.path
    }
}

/// Writes a whole table at once, atomically. Every row must have one value per header column.
pub fn write_csv_table(path: &Path, header: &[&str], rows: &[Vec<f64>]) -> io::Result<()> {
    let mut text = header_line(path, header)?;
    for row in rows {
        check_row_length(path, header.len(), row)?;
        push_row_line(&mut text, row);
    }
    write_atomic(path, text.as_bytes())
}

/// Appends `value` in the shortest notation that parses back to exactly the same `f64`.
pub(crate) fn push_number(text: &mut String, value: f64) {
    let plain_notation_range = 1e-3..1e7;
    if value == 0.0 || plain_notation_range.contains(&value.abs()) {
        write!(text, "{value}")
    } else {
        write!(text, "{value:e}")
    }
    .expect("formatting into a String cannot fail");
}

/// `value` as `push_number` writes it (messages use it too: 1e-300 is not 300 digits).
pub(crate) fn number_text(value: f64) -> String {
    let mut text = String::new();
    push_number(&mut text, value);
    text
}

/// The header line with its newline. Names are written unquoted, so characters that would need CSV
/// quoting are rejected instead.
fn header_line(path: &Path, header: &[&str]) -> io::Result<String> {
    if header.is_empty() {
        return Err(invalid_input(path, "a CSV table needs at least one column".to_string()));
    }
    if let Some(bad_name) = header.iter().find(|name| name.is_empty() || name.contains([',', '"', '\r', '\n'])) {
        return Err(invalid_input(
            path,
            format!("CSV column name {bad_name:?} is empty or contains a comma, quote or line break"),
        ));
    }
    Ok(header.join(",") + "\n")
}

fn check_row_length(path: &Path, column_count: usize, row: &[f64]) -> io::Result<()> {
    if row.len() == column_count {
        Ok(())
    } else {
        Err(invalid_input(path, format!("CSV row has {} values but the header has {column_count} columns", row.len())))
    }
}

fn push_row_line(text: &mut String, row: &[f64]) {
    for (index, &value) in row.iter().enumerate() {
        if index > 0 {
            text.push(',');
        }
        push_number(text, value);
    }
    text.push('\n');
}

fn invalid_input(path: &Path, message: String) -> io::Error {
    io::Error::new(io::ErrorKind::InvalidInput, format!("writing {}: {message}", path.display()))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::output::fresh_test_dir;
    use std::fs;

    fn parse_table(text: &str) -> (Vec<String>, Vec<Vec<f64>>) {
        let mut lines = text.lines();
        let header = lines.next().unwrap().split(',').map(str::to_string).collect();
        let rows = lines.map(|line| line.split(',').map(|field| field.parse().unwrap()).collect()).collect();
        (header, rows)
    }

    #[test]
    fn numbers_round_trip_exactly() {
        let values = [
            0.0,
            -0.0,
            1.0,
            -2.5,
            0.1,
            f64::from(0.1f32),
            f64::from(1.0e-7f32),
            f64::from(f32::MAX),
            f64::from(f32::MIN_POSITIVE),
            1e-3,
            9_999_999.999,
            1e7,
            1e-300,
            f64::MAX,
            f64::INFINITY,
            f64::NEG_INFINITY,
        ];
        for value in values {
            let mut text = String::new();
            push_number(&mut text, value);
            let parsed: f64 = text.parse().unwrap();
            assert_eq!(parsed.to_bits(), value.to_bits(), "{value:?} was written as {text}");
            assert!(text.len() <= 24, "{value:?} was written as the long string {text}");
        }
        let mut text = String::new();
        push_number(&mut text, f64::NAN);
        assert!(text.parse::<f64>().unwrap().is_nan());
    }

    #[test]
    fn time_series_file_holds_header_then_all_flushed_rows() {
        let dir = fresh_test_dir("csv_time_series");
        let path = dir.join("energy.csv");
        let mut series = TimeSeriesCsv::create(&path, &["time_s", "kinetic_energy_J"], &[]).unwrap();
        assert_eq!(fs::read_to_string(&path).unwrap(), "time_s,kinetic_energy_J\n");

        let rows = vec![vec![0.0, 0.0], vec![1e-4, f64::from(3.3e-9f32)], vec![0.0002, 12345.678]];
        series.push_row(&rows[0]).unwrap();
        series.push_row(&rows[1]).unwrap();
        series.flush().unwrap();
        assert_eq!(parse_table(&fs::read_to_string(&path).unwrap()).1, rows[..2]);

        series.push_row(&rows[2]).unwrap();
        series.flush().unwrap();
        let (header, written_rows) = parse_table(&fs::read_to_string(&path).unwrap());
        assert_eq!(header, ["time_s", "kinetic_energy_J"]);
        assert_eq!(written_rows, rows);
        assert_eq!(series.path(), path);
    }

    #[test]
    fn row_of_wrong_length_is_rejected_and_not_written() {
        let dir = fresh_test_dir("csv_wrong_row_length");
        let path = dir.join("series.csv");
        let mut series = TimeSeriesCsv::create(&path, &["time_s", "force_N"], &[]).unwrap();

        let error = series.push_row(&[1.0, 2.0, 3.0]).unwrap_err();
        assert_eq!(error.kind(), io::ErrorKind::InvalidInput);
        assert!(error.to_string().contains("series.csv"), "{error}");

        series.push_row(&[1.0, 2.0]).unwrap();
        series.flush().unwrap();
        assert_eq!(fs::read_to_string(&path).unwrap(), "time_s,force_N\n1,2\n");
    }

    #[test]
    fn column_names_that_need_quoting_are_rejected() {
        let dir = fresh_test_dir("csv_bad_header");
        for header in [&["time_s", "a,b"][..], &["x\"y"], &["line\nbreak"], &[""], &[]] {
            let error = TimeSeriesCsv::create(dir.join("bad.csv"), header, &[]).unwrap_err();
            assert_eq!(error.kind(), io::ErrorKind::InvalidInput, "{header:?}");
        }
        assert!(fs::read_dir(&dir).unwrap().next().is_none());
    }

    #[test]
    fn table_is_written_in_one_go() {
        let dir = fresh_test_dir("csv_table");
        let path = dir.join("psd.csv");
        let rows = vec![vec![1e-3, 0.25], vec![2e-3, 0.75]];

        write_csv_table(&path, &["diameter_m", "mass_fraction"], &rows).unwrap();

        assert_eq!(fs::read_to_string(&path).unwrap(), "diameter_m,mass_fraction\n0.001,0.25\n0.002,0.75\n");

        let error = write_csv_table(&path, &["diameter_m"], &rows).unwrap_err();
        assert_eq!(error.kind(), io::ErrorKind::InvalidInput);
        assert_eq!(parse_table(&fs::read_to_string(&path).unwrap()).1, rows);
    }
}
