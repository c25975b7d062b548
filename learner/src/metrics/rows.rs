//! Reading `metrics.csv` back: the one reader that `csr plot`, `csr sweep`, `csr bench` and
//! the learner's resume (which drops the rows past its checkpoint) share, on the `csv` crate.

use std::io;
use std::path::Path;

use serde::Deserialize;

use super::csv::HEADER;

/// One row of a `metrics.csv`: a scalar `value` of metric `key` at `env_step`, written
/// `wall_seconds` into the run.
#[derive(Debug, Clone, PartialEq, Deserialize)]
pub struct MetricRow {
    /// Env steps of the run when the value was recorded.
    pub env_step: u64,
    /// Seconds since the run started (a resumed run's go on from its checkpoint's).
    pub wall_seconds: f64,
    /// The metric's key (`docs/metrics.md`).
    pub key: String,
    /// Its value.
    pub value: f64,
}

/// The rows of `text`, the whole of a `metrics.csv` or any run of its lines (its header, if
/// there, is skipped). A torn last line (a run killed while it wrote) is left out; any other
/// line that is not a row is an error naming its line number in `text`.
pub fn parse_rows(text: &str) -> Result<Vec<MetricRow>, String> {
    let torn_tail = !text.is_empty() && !text.ends_with('\n');
    let lines = text.lines().count();
    let mut reader = csv::ReaderBuilder::new()
        .has_headers(false)
        .flexible(true)
        .from_reader(text.as_bytes());
    let mut rows = Vec::new();
    for record in reader.records() {
        let record = record.map_err(|e| e.to_string())?;
        let line = record.position().map_or(0, |p| p.line());
        if line == 1 && record.iter().eq(HEADER.split(',')) {
            continue;
        }
        match record.deserialize::<MetricRow>(None) {
            Ok(row) => rows.push(row),
            Err(_) if torn_tail && line as usize == lines => break,
            Err(e) => return Err(format!("line {line}: {e}")),
        }
    }
    Ok(rows)
}

/// The rows of the `metrics.csv` at `path` ([`parse_rows`]); errors name the file.
pub fn read_rows(path: &Path) -> io::Result<Vec<MetricRow>> {
    let text = std::fs::read_to_string(path)
        .map_err(|e| io::Error::new(e.kind(), format!("{}: {e}", path.display())))?;
    parse_rows(&text).map_err(|why| {
        io::Error::new(
            io::ErrorKind::InvalidData,
            format!("{}: {why}", path.display()),
        )
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rows_parse_with_or_without_the_header_and_a_torn_last_line_is_left_out() {
        let row = |env_step, key: &str, value| MetricRow {
            env_step,
            wall_seconds: 1.5,
            key: key.into(),
            value,
        };
        let text = format!("{HEADER}\n100,1.500,charts/SPS,10\n200,1.500,eval/success_rate,0.5\n");
        let rows = parse_rows(&text).unwrap();
        assert_eq!(
            rows,
            [
                row(100, "charts/SPS", 10.0),
                row(200, "eval/success_rate", 0.5)
            ]
        );
        // A tail of the file (from a whole line), as `csr sweep` reads it.
        assert_eq!(
            parse_rows("200,1.500,eval/success_rate,0.5\n").unwrap(),
            rows[1..]
        );
        // A run killed mid-line.
        assert_eq!(parse_rows(&format!("{text}300,1.5")).unwrap(), rows);
        assert_eq!(parse_rows("").unwrap(), []);
    }

    #[test]
    fn a_bad_row_before_the_end_is_an_error_naming_its_line() {
        let text = format!("{HEADER}\n100,1.500,charts/SPS,ten\n200,1.500,charts/SPS,1\n");
        let err = parse_rows(&text).unwrap_err();
        assert!(err.starts_with("line 2:"), "{err}");
        let err = parse_rows("100,1.5,charts/SPS\n200,1.5,charts/SPS,1\n").unwrap_err();
        assert!(err.starts_with("line 1:"), "{err}");
    }
}
