//! Stage `input`, measured returns: the return positions of a square test
//! measured by hand (a tape measure, a mark on the floor), read from CSV.
//!
//! In: a CSV file with a header: `x_m`, `y_m` (the position where the robot
//! stopped, in the lap-start frame: x along the initial heading, y to the
//! left, metres), `direction` (`cw` or `ccw`) and optionally `lap` and
//! `theta_rad`. Out: the [`MeasuredReturn`]s in file order, or an error
//! naming the file, the row and the column.

use std::path::{Path, PathBuf};

use crate::calibrate::umbmark::Direction;

/// One measured return.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MeasuredReturn {
    /// The row's lap number, when the file has a `lap` column.
    pub lap: Option<u64>,
    /// The lap's direction, when the file has a `direction` column.
    pub direction: Option<Direction>,
    /// Forward of the start, along the initial heading, m.
    pub x_m: f64,
    /// To the left of the start, m.
    pub y_m: f64,
    /// Heading change from the start, counter-clockwise positive, rad
    /// (when measured).
    pub theta_rad: Option<f64>,
}

/// Why a returns file cannot be read.
#[derive(Debug, thiserror::Error)]
// Variant fields are named in the messages; they need no documentation of their own.
#[allow(missing_docs)]
pub enum ReturnsError {
    /// The file cannot be opened or read as CSV.
    #[error("cannot read {path}: {reason}")]
    Unreadable { path: PathBuf, reason: String },
    /// A column the file must have is not in its header.
    #[error("{path}: no column {column} in the header ({found}); {hint}")]
    MissingColumn {
        path: PathBuf,
        column: &'static str,
        found: String,
        hint: String,
    },
    /// A column is in another unit than metres or radians.
    #[error(
        "{path}: column {column} is in {unit}; umbmark takes {wanted} (write the values in metres and name the column {wanted})"
    )]
    Unit {
        path: PathBuf,
        column: String,
        unit: &'static str,
        wanted: String,
    },
    /// A value is not what its column holds.
    #[error("{path}, row {row}, column {column}: {value:?} is not {what}")]
    Value {
        path: PathBuf,
        row: usize,
        column: &'static str,
        value: String,
        what: &'static str,
    },
    /// The file has no row.
    #[error("{path}: no return in the file (a header and one row per lap are needed)")]
    Empty { path: PathBuf },
}

/// Units written into column names that are not the metres and radians
/// umbmark takes.
const OTHER_UNITS: &[(&str, &str)] = &[
    ("_mm", "millimetres"),
    ("_cm", "centimetres"),
    ("_in", "inches"),
    ("_ft", "feet"),
    ("_deg", "degrees"),
];

/// Reads the measured returns of `path`.
pub fn read_returns(path: &Path) -> Result<Vec<MeasuredReturn>, ReturnsError> {
    let unreadable = |reason: String| ReturnsError::Unreadable {
        path: path.to_path_buf(),
        reason,
    };
    let bytes = super::read_small(path).map_err(|e| unreadable(e.to_string()))?;
    let mut reader = csv::ReaderBuilder::new()
        .trim(csv::Trim::All)
        .from_reader(bytes.as_slice());
    let header: Vec<String> = reader
        .headers()
        .map_err(|e| unreadable(e.to_string()))?
        .iter()
        .map(|h| h.to_ascii_lowercase())
        .collect();
    for name in &header {
        for (suffix, unit) in OTHER_UNITS {
            if let Some(stem) = name.strip_suffix(suffix) {
                let wanted = if *suffix == "_deg" {
                    format!("{stem}_rad")
                } else {
                    format!("{stem}_m")
                };
                return Err(ReturnsError::Unit {
                    path: path.to_path_buf(),
                    column: name.clone(),
                    unit,
                    wanted,
                });
            }
        }
    }
    let column = |name: &'static str| header.iter().position(|h| h == name);
    let required = |name: &'static str| {
        column(name).ok_or_else(|| ReturnsError::MissingColumn {
            path: path.to_path_buf(),
            column: name,
            found: header.join(", "),
            hint: "the header is lap, direction, x_m, y_m and optionally theta_rad".to_string(),
        })
    };
    let (x, y) = (required("x_m")?, required("y_m")?);
    let (lap, direction, theta) = (column("lap"), column("direction"), column("theta_rad"));
    let mut returns = Vec::new();
    for (i, record) in reader.records().enumerate() {
        // Row 1 is the header.
        let row = i + 2;
        let record = record.map_err(|e| unreadable(e.to_string()))?;
        let field = |index: usize| record.get(index).unwrap_or("").to_string();
        let value_error =
            |column: &'static str, value: String, what: &'static str| ReturnsError::Value {
                path: path.to_path_buf(),
                row,
                column,
                value,
                what,
            };
        let number = |index: usize, name: &'static str| {
            let text = field(index);
            text.parse::<f64>()
                .ok()
                .filter(|v| v.is_finite())
                .ok_or_else(|| value_error(name, text, "a number of metres"))
        };
        let theta_rad = match theta.map(field).filter(|t| !t.is_empty()) {
            None => None,
            Some(text) => Some(
                text.parse::<f64>()
                    .ok()
                    .filter(|v| v.is_finite())
                    .ok_or_else(|| value_error("theta_rad", text, "a number of radians"))?,
            ),
        };
        returns.push(MeasuredReturn {
            lap: match lap.map(field) {
                None => None,
                Some(text) => Some(
                    text.parse::<u64>()
                        .map_err(|_| value_error("lap", text, "a lap number"))?,
                ),
            },
            direction: match direction.map(field) {
                None => None,
                Some(text) => Some(match text.to_ascii_lowercase().as_str() {
                    "cw" => Direction::Cw,
                    "ccw" => Direction::Ccw,
                    _ => return Err(value_error("direction", text, "cw or ccw")),
                }),
            },
            x_m: number(x, "x_m")?,
            y_m: number(y, "y_m")?,
            theta_rad,
        });
    }
    if returns.is_empty() {
        return Err(ReturnsError::Empty {
            path: path.to_path_buf(),
        });
    }
    Ok(returns)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn read(text: &str) -> Result<Vec<MeasuredReturn>, ReturnsError> {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("returns.csv");
        std::fs::write(&path, text).unwrap();
        read_returns(&path)
    }

    #[test]
    fn reads_rows_with_and_without_headings() {
        let rows =
            read("lap,direction,x_m,y_m,theta_rad\n1,cw,0.012,-0.004,0.01\n2, CCW ,-0.02,0.03,\n")
                .unwrap();
        assert_eq!(rows.len(), 2);
        assert_eq!(rows[0].direction, Some(Direction::Cw));
        assert_eq!(rows[0].theta_rad, Some(0.01));
        assert_eq!(rows[1].direction, Some(Direction::Ccw));
        assert_eq!(rows[1].theta_rad, None);
        assert_eq!((rows[1].x_m, rows[1].y_m), (-0.02, 0.03));
    }

    #[test]
    fn bad_rows_name_the_row_and_the_column() {
        let text = read("lap,direction,x_m,y_m\n1,cw,0.01,0.02\n2,ccw,twelve,0.02\n")
            .unwrap_err()
            .to_string();
        assert!(
            text.contains("row 3, column x_m: \"twelve\" is not a number"),
            "{text}"
        );
        let text = read("lap,direction,x_m,y_m\n1,left,0.01,0.02\n")
            .unwrap_err()
            .to_string();
        assert!(text.contains("row 2, column direction"), "{text}");
        let text = read("lap,direction,x_m\n1,cw,0.01\n")
            .unwrap_err()
            .to_string();
        assert!(
            text.contains("no column y_m in the header (lap, direction, x_m)"),
            "{text}"
        );
        let text = read("lap,direction,x_mm,y_mm\n1,cw,10,20\n")
            .unwrap_err()
            .to_string();
        assert!(
            text.contains("column x_mm is in millimetres; umbmark takes x_m"),
            "{text}"
        );
        let text = read("lap,direction,x_m,y_m\n").unwrap_err().to_string();
        assert!(text.contains("no return in the file"), "{text}");
    }
}
