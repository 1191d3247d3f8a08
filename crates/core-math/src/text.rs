//! Small text helpers shared by the crates' file readers.

/// Splits a CSV line on commas outside double quotes (RFC 4180: `""` inside quotes is one
/// quote), each field trimmed and unquoted.
///
/// ```
/// use core_math::text::split_csv;
/// assert_eq!(split_csv(r#"a, "b,c" ,"say ""hi""""#), ["a", "b,c", r#"say "hi""#]);
/// ```
pub fn split_csv(line: &str) -> Vec<String> {
    let mut out = Vec::new();
    let mut cur = String::new();
    let mut quoted = false;
    let mut chars = line.chars().peekable();
    while let Some(c) = chars.next() {
        match c {
            '"' if quoted && chars.peek() == Some(&'"') => {
                cur.push('"');
                chars.next();
            }
            '"' => quoted = !quoted,
            ',' if !quoted => out.push(std::mem::take(&mut cur).trim().to_string()),
            _ => cur.push(c),
        }
    }
    out.push(cur.trim().to_string());
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn quotes_commas_and_empty_fields() {
        assert_eq!(split_csv("1,2,3"), ["1", "2", "3"]);
        assert_eq!(split_csv("\"x, y\",,z"), ["x, y", "", "z"]);
        assert_eq!(split_csv(""), [""]);
        assert_eq!(split_csv("\"a\"\"b\""), ["a\"b"]);
    }
}
