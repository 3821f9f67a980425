//! Small helpers for the SVG this module writes by hand (colour bars, the line chart).

/// `s` with `& < > " '` escaped, safe in SVG and HTML text and in quoted attributes.
pub fn escape(s: &str) -> String {
    let mut out = String::with_capacity(s.len());
    for c in s.chars() {
        match c {
            '&' => out.push_str("&amp;"),
            '<' => out.push_str("&lt;"),
            '>' => out.push_str("&gt;"),
            '"' => out.push_str("&quot;"),
            '\'' => out.push_str("&#39;"),
            c => out.push(c),
        }
    }
    out
}

/// `#rrggbb`.
pub(crate) fn rgb(c: [u8; 3]) -> String {
    format!("#{:02x}{:02x}{:02x}", c[0], c[1], c[2])
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn escapes_and_colours() {
        assert_eq!(escape("<&>\"'x"), "&lt;&amp;&gt;&quot;&#39;x");
        assert_eq!(rgb([255, 0, 16]), "#ff0010");
    }
}
