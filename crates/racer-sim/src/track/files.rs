//! Reading track files: `.npy` (header checked before the parser sees it) and CSV, as rows
//! `[cx, cy, ix, iy, ox, oy]`.

use super::*;

/// numpy's own default `max_header_size`: it writes headers of about 128 bytes and refuses
/// to parse longer ones than this without being told to.
pub(super) const NPY_MAX_HEADER: usize = 10_000;

/// Checks what npyz trusts in a `.npy` header before it parses it: it allocates the header
/// length it reads, parses the text recursively, and multiplies the shape's dimensions
/// unchecked (a panic in debug builds). Bytes without the magic are left to npyz's errors.
pub(super) fn check_npy_header(file: &str, bytes: &[u8]) -> Result<(), TrackError> {
    if bytes.len() < 10 || &bytes[..6] != b"\x93NUMPY" {
        return Ok(());
    }
    let (len, start) = match bytes[6] {
        1 => (u16::from_le_bytes([bytes[8], bytes[9]]) as usize, 10),
        2 | 3 if bytes.len() >= 12 => (
            u32::from_le_bytes([bytes[8], bytes[9], bytes[10], bytes[11]]) as usize,
            12,
        ),
        _ => return Ok(()),
    };
    if len > NPY_MAX_HEADER {
        return Err(invalid(
            file,
            format!("the .npy header claims {len} bytes; numpy writes about 128 and at most {NPY_MAX_HEADER} are read"),
        ));
    }
    let Some(text) = bytes.get(start..start + len) else {
        return Err(invalid(
            file,
            format!(
                "truncated .npy file: the header claims {len} bytes but only {} follow",
                bytes.len() - start
            ),
        ));
    };
    let (mut depth, mut max_depth, mut quote, mut escaped) = (0usize, 0usize, None, false);
    for &c in text {
        match quote {
            Some(_) if escaped => escaped = false,
            Some(_) if c == b'\\' => escaped = true,
            Some(q) if c == q => quote = None,
            Some(_) => {}
            None => match c {
                b'\'' | b'"' => quote = Some(c),
                b'(' | b'[' | b'{' => {
                    depth += 1;
                    max_depth = max_depth.max(depth);
                }
                b')' | b']' | b'}' => depth = depth.saturating_sub(1),
                _ => {}
            },
        }
    }
    // A float array's header nests two deep; record dtypes a few more.
    if max_depth > 8 {
        return Err(invalid(
            file,
            format!("the .npy header nests brackets {max_depth} deep; expected a plain dict such as {{'descr': '<f8', 'fortran_order': False, 'shape': (112, 6)}}"),
        ));
    }
    for key in [&b"'shape'"[..], &b"\"shape\""[..]] {
        let mut from = 0;
        while let Some(at) = find(&text[from..], key) {
            from += at + key.len();
            let rest = &text[from..];
            let Some(open) = rest.iter().position(|&c| !(c.is_ascii_whitespace() || c == b':')) else {
                break;
            };
            if !matches!(rest[open], b'(' | b'[') {
                continue;
            }
            let Some(close) = rest[open..].iter().position(|&c| matches!(c, b')' | b']')) else {
                break;
            };
            let dims = &rest[open + 1..open + close];
            let mut elements: Option<u64> = Some(1);
            for d in String::from_utf8_lossy(dims).split(',') {
                let d: String = d
                    .trim()
                    .trim_end_matches(['L', 'l'])
                    .chars()
                    .filter(|&c| c != '_')
                    .collect();
                if d.is_empty() {
                    continue;
                }
                // Zero dimensions still enter npyz's stride products, so count them as 1.
                elements = match d.parse::<u64>() {
                    Ok(v) => elements.and_then(|e| e.checked_mul(v.max(1))),
                    Err(_) => None,
                };
            }
            if elements.is_none() {
                return Err(invalid(
                    file,
                    format!(
                        "the .npy shape ({}) is not a tuple of integers with a representable product; expected (N, 6)",
                        String::from_utf8_lossy(dims).chars().take(80).collect::<String>()
                    ),
                ));
            }
        }
    }
    Ok(())
}

pub(super) fn find(haystack: &[u8], needle: &[u8]) -> Option<usize> {
    haystack.windows(needle.len()).position(|w| w == needle)
}

pub(super) fn rows_from_npy(file: &str, bytes: &[u8]) -> Result<Vec<[f64; 6]>, TrackError> {
    check_npy_header(file, bytes)?;
    let npy = npyz::NpyFile::new(bytes).map_err(|e| invalid(file, format!("not a readable .npy file: {e}")))?;
    let shape = npy.shape().to_vec();
    if shape.len() != 2 || shape[1] != 6 {
        return Err(invalid(
            file,
            format!("array shape is {shape:?}; expected (N, 6): center x,y | inner x,y | outer x,y"),
        ));
    }
    if shape[0] > MAX_ROWS as u64 {
        return Err(too_many_rows(file, &shape[0].to_string()));
    }
    if npy.order() == npyz::Order::Fortran {
        return Err(invalid(
            file,
            "Fortran-ordered arrays are not supported; save with C order",
        ));
    }
    let dtype = npy.dtype();
    let f64_dtype = <f64 as npyz::AutoSerialize>::default_dtype();
    let f32_dtype = <f32 as npyz::AutoSerialize>::default_dtype();
    let item = if dtype == f64_dtype {
        8
    } else if dtype == f32_dtype {
        4
    } else {
        return Err(invalid(
            file,
            format!("dtype {} is not supported; expected float64 or float32", dtype.descr()),
        ));
    };
    let needed = shape[0] as usize * 6 * item;
    let header = npy.header().clone();
    let data = npy.into_inner();
    if data.len() < needed {
        return Err(invalid(
            file,
            format!(
                "truncated .npy file: shape ({}, 6) of {} needs {needed} data bytes, the file has {}",
                shape[0],
                dtype.descr(),
                data.len()
            ),
        ));
    }
    let npy = npyz::NpyFile::with_header(header, data);
    let values: Vec<f64> = if item == 8 {
        npy.into_vec::<f64>()
            .map_err(|e| invalid(file, format!("cannot read f64 data: {e}")))?
    } else {
        npy.into_vec::<f32>()
            .map_err(|e| invalid(file, format!("cannot read f32 data: {e}")))?
            .into_iter()
            .map(f64::from)
            .collect()
    };
    Ok(values
        .chunks_exact(6)
        .map(|c| [c[0], c[1], c[2], c[3], c[4], c[5]])
        .collect())
}

/// A line as quoted in an error: its start, so a megabyte-long line makes a short message.
pub(super) fn quote_line(line: &str) -> String {
    pub(super) const MAX: usize = 60;
    match line.char_indices().nth(MAX) {
        Some((at, _)) => format!("{:?}…", &line[..at]),
        None => format!("{line:?}"),
    }
}

pub(super) fn rows_from_csv(file: &str, text: &str) -> Result<Vec<[f64; 6]>, TrackError> {
    // Spreadsheet exports often start with a byte-order mark, which would make the first
    // row look like a header and silently drop it.
    let text = text.strip_prefix('\u{feff}').unwrap_or(text);
    let mut rows = Vec::new();
    let mut seen_content = false;
    for (lineno, line) in text.lines().enumerate() {
        let line = line.trim();
        if line.is_empty() || line.starts_with('#') {
            continue;
        }
        let first_content = !seen_content;
        seen_content = true;
        let fields: Vec<&str> = line.split(',').map(str::trim).collect();
        let parsed: Result<Vec<f64>, _> = fields.iter().map(|f| f.parse::<f64>()).collect();
        match parsed {
            Ok(v) if v.len() == 6 => rows.push([v[0], v[1], v[2], v[3], v[4], v[5]]),
            Ok(v) => {
                return Err(invalid(
                    file,
                    format!(
                        "line {}: {} values; expected 6 (center x,y, inner x,y, outer x,y)",
                        lineno + 1,
                        v.len()
                    ),
                ))
            }
            // A header names the columns; a first line with some numbers is a broken row.
            Err(_) if first_content && fields.iter().all(|f| f.parse::<f64>().is_err()) => continue,
            Err(_) => {
                return Err(invalid(
                    file,
                    format!(
                        "line {}: {} is not six comma-separated numbers",
                        lineno + 1,
                        quote_line(line)
                    ),
                ))
            }
        }
        if rows.len() > MAX_ROWS {
            return Err(too_many_rows(file, &format!("more than {MAX_ROWS}")));
        }
    }
    Ok(rows)
}
