//! The YAML that robots' calibration files use, and no more: block mappings by indentation,
//! scalars, flow sequences (`[1, 2, 3]`, which may run over several lines) and `#` comments, as
//! ROS's camera_calibration writes camera_info files. The result is flat: `camera_matrix.data`
//! names the `data` list under `camera_matrix`.

use crate::error::{Error, Result};
use std::collections::BTreeMap;
use std::path::Path;

/// A value: one scalar or a flow sequence of scalars.
#[derive(Clone, Debug, PartialEq)]
pub enum Value {
    /// A scalar, quotes removed.
    Scalar(String),
    /// A flow sequence.
    List(Vec<String>),
}

/// A parsed file: dotted key paths to values.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Doc {
    path: std::path::PathBuf,
    values: BTreeMap<String, Value>,
}

impl Doc {
    /// Parses `text` (read from `path`, which errors name).
    ///
    /// # Errors
    /// [`Error::Format`] naming the line for a line that is not `key: value`, `key:` or a
    /// continuation of a flow sequence, or for an unclosed sequence.
    pub fn parse(path: &Path, text: &str) -> Result<Doc> {
        let mut values = BTreeMap::new();
        // (indent, key) of the open mappings.
        let mut stack: Vec<(usize, String)> = Vec::new();
        let mut pending: Option<(String, String, usize)> = None;
        for (n, raw) in text.lines().enumerate() {
            let line = strip_comment(raw);
            if let Some((key, mut acc, start)) = pending.take() {
                acc.push(' ');
                acc.push_str(line.trim());
                if acc.contains(']') {
                    values.insert(key, Value::List(flow_items(path, &acc, start)?));
                } else {
                    pending = Some((key, acc, start));
                }
                continue;
            }
            if line.trim().is_empty() || line.trim() == "---" {
                continue;
            }
            let indent = line.len() - line.trim_start().len();
            let Some((key, value)) = line.trim().split_once(':') else {
                return Err(Error::format(
                    path,
                    format!(
                        "line {}: expected `key: value`, got `{}`",
                        n + 1,
                        line.trim()
                    ),
                ));
            };
            while stack.last().is_some_and(|(i, _)| *i >= indent) {
                stack.pop();
            }
            let key = unquote(key.trim());
            let full = stack
                .iter()
                .map(|(_, k)| k.as_str())
                .chain([key.as_str()])
                .collect::<Vec<_>>()
                .join(".");
            let value = value.trim();
            if value.is_empty() {
                stack.push((indent, key));
            } else if value.starts_with('[') {
                if value.contains(']') {
                    values.insert(full, Value::List(flow_items(path, value, n + 1)?));
                } else {
                    pending = Some((full, value.to_string(), n + 1));
                }
            } else {
                values.insert(full, Value::Scalar(unquote(value)));
            }
        }
        if let Some((key, _, start)) = pending {
            return Err(Error::format(
                path,
                format!("line {start}: `{key}`: the sequence `[` is never closed"),
            ));
        }
        Ok(Doc {
            path: path.to_path_buf(),
            values,
        })
    }

    /// Reads and parses `path`.
    ///
    /// # Errors
    /// An unreadable file, or as [`Doc::parse`].
    pub fn read(path: &Path) -> Result<Doc> {
        let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
        Doc::parse(path, &text)
    }

    /// The value at `key`, if there.
    pub fn get(&self, key: &str) -> Option<&Value> {
        self.values.get(key)
    }

    /// True when `key` is there.
    pub fn has(&self, key: &str) -> bool {
        self.values.contains_key(key)
    }

    /// The scalar at `key`.
    ///
    /// # Errors
    /// [`Error::Format`] naming the key when it is missing or a list.
    pub fn scalar(&self, key: &str) -> Result<&str> {
        match self.values.get(key) {
            Some(Value::Scalar(s)) => Ok(s),
            Some(Value::List(_)) => Err(self.bad(key, "is a list, expected one value")),
            None => Err(self.bad(key, "is missing")),
        }
    }

    /// The finite number at `key`.
    ///
    /// # Errors
    /// [`Error::Format`] naming the key when it is missing or not a finite number.
    pub fn number(&self, key: &str) -> Result<f64> {
        let s = self.scalar(key)?;
        s.parse::<f64>()
            .ok()
            .filter(|v| v.is_finite())
            .ok_or_else(|| self.bad(key, &format!("`{s}` is not a finite number")))
    }

    /// The list of `len` finite numbers at `key` (any length when `len` is None).
    ///
    /// # Errors
    /// [`Error::Format`] naming the key when it is missing, not a list, of another length, or
    /// holds something that is not a finite number.
    pub fn numbers(&self, key: &str, len: Option<usize>) -> Result<Vec<f64>> {
        let items = match self.values.get(key) {
            Some(Value::List(items)) => items,
            Some(Value::Scalar(_)) => return Err(self.bad(key, "is one value, expected a list")),
            None => return Err(self.bad(key, "is missing")),
        };
        if let Some(n) = len.filter(|&n| n != items.len()) {
            return Err(self.bad(key, &format!("holds {} numbers, expected {n}", items.len())));
        }
        items
            .iter()
            .map(|s| {
                s.parse::<f64>()
                    .ok()
                    .filter(|v| v.is_finite())
                    .ok_or_else(|| self.bad(key, &format!("`{s}` is not a finite number")))
            })
            .collect()
    }

    fn bad(&self, key: &str, why: &str) -> Error {
        Error::format(&self.path, format!("`{key}` {why}"))
    }
}

fn strip_comment(line: &str) -> &str {
    // A `#` starts a comment at the line start or after a space (not inside a quoted scalar:
    // calibration files quote only names, which hold no `#`).
    match line
        .find(" #")
        .map(|i| i + 1)
        .or_else(|| line.trim_start().starts_with('#').then_some(0))
    {
        Some(i) => &line[..i],
        None => line,
    }
}

fn unquote(s: &str) -> String {
    let s = s.trim();
    for q in ['"', '\''] {
        if s.len() >= 2 && s.starts_with(q) && s.ends_with(q) {
            return s[1..s.len() - 1].to_string();
        }
    }
    s.to_string()
}

fn flow_items(path: &Path, text: &str, line: usize) -> Result<Vec<String>> {
    let t = text.trim();
    let inner = t
        .strip_prefix('[')
        .and_then(|r| r.strip_suffix(']'))
        .ok_or_else(|| {
            Error::format(
                path,
                format!("line {line}: `{t}` is not a `[a, b, ...]` sequence"),
            )
        })?;
    if inner.trim().is_empty() {
        return Ok(Vec::new());
    }
    Ok(inner.split(',').map(unquote).collect())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_camera_calibration_file_parses_flat() {
        let text = "image_width: 640\nimage_height: 480\ncamera_name: \"head_camera\"\n\
            camera_matrix:\n  rows: 3\n  cols: 3\n  data: [525, 0, 319.5,\n    0, 525, 239.5, 0, 0, 1]\n\
            # a comment\ndistortion_model: plumb_bob  # trailing\n\
            distortion_coefficients:\n  rows: 1\n  cols: 5\n  data: [0.1, -0.2, 0, 0, 0]\n";
        let d = Doc::parse(Path::new("cam.yaml"), text).unwrap();
        assert_eq!(d.number("image_width").unwrap(), 640.0);
        assert_eq!(d.scalar("camera_name").unwrap(), "head_camera");
        assert_eq!(d.scalar("distortion_model").unwrap(), "plumb_bob");
        assert_eq!(
            d.numbers("camera_matrix.data", Some(9)).unwrap(),
            vec![525.0, 0.0, 319.5, 0.0, 525.0, 239.5, 0.0, 0.0, 1.0]
        );
        assert_eq!(
            d.numbers("distortion_coefficients.data", None)
                .unwrap()
                .len(),
            5
        );
        assert_eq!(d.number("camera_matrix.rows").unwrap(), 3.0);
    }

    #[test]
    fn errors_name_the_file_and_the_key_or_line() {
        let p = Path::new("cam.yaml");
        let e = Doc::parse(p, "a: 1\nnot a mapping\n")
            .unwrap_err()
            .to_string();
        assert!(e.contains("cam.yaml") && e.contains("line 2"), "{e}");
        let e = Doc::parse(p, "k: [1, 2\n").unwrap_err().to_string();
        assert!(e.contains("never closed"), "{e}");
        let d = Doc::parse(p, "k: [1, x]\nn: nan\n").unwrap();
        let e = d.numbers("k", None).unwrap_err().to_string();
        assert!(e.contains("`k`") && e.contains("`x`"), "{e}");
        assert!(
            d.numbers("k", Some(3))
                .unwrap_err()
                .to_string()
                .contains("expected 3")
        );
        assert!(d.number("n").unwrap_err().to_string().contains("finite"));
        assert!(
            d.number("missing")
                .unwrap_err()
                .to_string()
                .contains("missing")
        );
    }
}
