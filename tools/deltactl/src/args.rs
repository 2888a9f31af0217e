//! Parsers for command-line values, with errors that name the value and what is allowed.

/// Parses "A,B,C" into three finite numbers.
pub fn triple(text: &str) -> Result<[f64; 3], String> {
    let parts: Vec<&str> = text.split(',').map(str::trim).collect();
    if parts.len() != 3 {
        return Err(format!(
            "expected three comma-separated numbers A,B,C, got {} value(s) in '{text}'",
            parts.len()
        ));
    }
    let mut out = [0.0; 3];
    for (i, p) in parts.iter().enumerate() {
        let v: f64 = p
            .parse()
            .map_err(|_| format!("component {} '{p}' is not a number", i + 1))?;
        if !v.is_finite() {
            return Err(format!(
                "component {} is {v}; allowed: a finite number",
                i + 1
            ));
        }
        out[i] = v;
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::triple;

    #[test]
    fn parses_and_rejects() {
        assert_eq!(triple("0, 0,-1").unwrap(), [0.0, 0.0, -1.0]);
        assert!(triple("1,2").unwrap_err().contains("three"));
        assert!(triple("1,x,3").unwrap_err().contains("component 2"));
        assert!(triple("1,2,nan").unwrap_err().contains("finite"));
    }
}
