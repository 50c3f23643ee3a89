//! A reader for the NumPy `.npy` format (versions 1-3), enough for EgoVid's `intri.npy` and MANO's
//! `.npz` members: a dense float32/float64 (or 32/64-bit integer) array in either byte order, C or
//! Fortran order, widened to f64. Anything else is a clear error.

use std::path::Path;

#[derive(Debug, Clone, PartialEq)]
pub struct NpyArray {
    pub shape: Vec<usize>,
    /// Values in C (row-major) order, widened to f64.
    pub data: Vec<f64>,
}

/// Why an `.npy` file could not be read.
#[derive(Debug, thiserror::Error)]
pub enum NpyError {
    #[error("cannot read")]
    Read(#[source] std::io::Error),
    #[error("{0}")]
    Format(String),
}

pub fn read_npy(path: &Path) -> Result<NpyArray, NpyError> {
    let bytes = std::fs::read(path).map_err(NpyError::Read)?;
    parse_npy(&bytes).map_err(NpyError::Format)
}

pub fn parse_npy(b: &[u8]) -> Result<NpyArray, String> {
    if b.len() < 10 || &b[..6] != b"\x93NUMPY" {
        return Err("not a .npy file (bad magic)".into());
    }
    let major = b[6];
    let (hlen, hstart) = match major {
        1 => (u16::from_le_bytes([b[8], b[9]]) as usize, 10),
        2 | 3 if b.len() >= 12 => (u32::from_le_bytes([b[8], b[9], b[10], b[11]]) as usize, 12),
        _ => return Err(format!("unsupported .npy version {major}")),
    };
    let header = b.get(hstart..hstart + hlen).ok_or("header runs past the end of the file")?;
    let header = std::str::from_utf8(header).map_err(|_| "header is not text")?;
    let descr = dict_value(header, "descr").ok_or("header has no 'descr'")?;
    let descr = descr.trim_matches(|c| c == '\'' || c == '"');
    let fortran = dict_value(header, "fortran_order").ok_or("header has no 'fortran_order'")? == "True";
    let shape_s = dict_value(header, "shape").ok_or("header has no 'shape'")?;
    let shape: Vec<usize> = shape_s
        .trim_matches(|c| c == '(' || c == ')')
        .split(',')
        .map(str::trim)
        .filter(|s| !s.is_empty())
        .map(|s| s.parse::<usize>().map_err(|_| format!("bad shape {shape_s}")))
        .collect::<Result<_, _>>()?;
    // Checked: a crafted shape (2^63 + 1, 2) must not wrap to a small count and pass the length check.
    let n = shape
        .iter()
        .try_fold(1usize, |n, &d| n.checked_mul(d))
        .ok_or_else(|| format!("shape {shape_s} holds more values than memory can"))?;
    // (bytes, big-endian, kind): f = float, i = signed, u = unsigned integer (index tables).
    let (width, big, kind) = match descr.as_bytes() {
        [o @ (b'<' | b'>' | b'|' | b'='), k @ (b'f' | b'i' | b'u'), w @ (b'4' | b'8')] => ((*w - b'0') as usize, *o == b'>', *k),
        _ => return Err(format!("dtype {descr} is not a 4- or 8-byte float or integer")),
    };
    let body = &b[hstart + hlen..];
    let bytes = n.checked_mul(width).ok_or_else(|| format!("shape {shape_s} holds more bytes than memory can"))?;
    if body.len() < bytes {
        return Err(format!("data is truncated: {} bytes for {n} values of {width} bytes", body.len()));
    }
    let mut data: Vec<f64> = body[..bytes]
        .chunks_exact(width)
        .map(|c| {
            let mut a = [0u8; 8];
            a[..width].copy_from_slice(c);
            if big {
                a[..width].reverse();
            }
            match (kind, width) {
                (b'f', 4) => f32::from_le_bytes(a[..4].try_into().unwrap()) as f64,
                (b'f', _) => f64::from_le_bytes(a),
                (b'i', 4) => i32::from_le_bytes(a[..4].try_into().unwrap()) as f64,
                (b'i', _) => i64::from_le_bytes(a) as f64,
                (_, 4) => u32::from_le_bytes(a[..4].try_into().unwrap()) as f64,
                _ => u64::from_le_bytes(a) as f64,
            }
        })
        .collect();
    if fortran && shape.len() == 2 {
        let (r, c) = (shape[0], shape[1]);
        data = (0..r * c).map(|k| data[(k % c) * r + k / c]).collect();
    } else if fortran && shape.len() > 2 {
        return Err("Fortran-ordered arrays of more than 2 dimensions are not supported".into());
    }
    Ok(NpyArray { shape, data })
}

/// The raw text of `'key': value` in a Python dict literal (value up to the next top-level comma).
fn dict_value<'a>(header: &'a str, key: &str) -> Option<&'a str> {
    let at = header.find(&format!("'{key}'")).or_else(|| header.find(&format!("\"{key}\"")))?;
    let rest = &header[at + key.len() + 2..];
    let rest = rest.trim_start().strip_prefix(':')?.trim_start();
    let mut depth = 0;
    for (i, c) in rest.char_indices() {
        match c {
            '(' | '[' => depth += 1,
            ')' | ']' => depth -= 1,
            ',' | '}' if depth == 0 => return Some(rest[..i].trim()),
            _ => {}
        }
    }
    None
}

/// Why an `.npz` could not be read.
#[derive(Debug, thiserror::Error)]
pub enum NpzError {
    #[error("not an .npz (zip) file")]
    NotZip(#[source] zip::result::ZipError),
    #[error("member {index} of the .npz")]
    Member { index: usize, source: zip::result::ZipError },
    #[error("{name}")]
    Read { name: String, source: std::io::Error },
    #[error("{name}: {message}")]
    Array { name: String, message: String },
}

/// Reads every array of an `.npz` (a zip of `.npy` files, stored or deflated), by name without `.npy`.
pub fn read_npz(bytes: &[u8]) -> Result<std::collections::BTreeMap<String, NpyArray>, NpzError> {
    use std::io::Read;
    let mut zip = zip::ZipArchive::new(std::io::Cursor::new(bytes)).map_err(NpzError::NotZip)?;
    let mut out = std::collections::BTreeMap::new();
    for i in 0..zip.len() {
        let mut f = zip.by_index(i).map_err(|source| NpzError::Member { index: i, source })?;
        let name = f.name().trim_end_matches(".npy").to_owned();
        let mut buf = Vec::new();
        f.read_to_end(&mut buf).map_err(|source| NpzError::Read { name: name.clone(), source })?;
        let a = parse_npy(&buf).map_err(|message| NpzError::Array { name: name.clone(), message })?;
        out.insert(name, a);
    }
    Ok(out)
}

/// Serialises a C-ordered float64 array as .npy version 1 (used by tests and fixtures).
pub fn to_npy_f64(shape: &[usize], data: &[f64]) -> Vec<u8> {
    let dims: Vec<String> = shape.iter().map(|d| d.to_string()).collect();
    let shape_s = if dims.len() == 1 { format!("({},)", dims[0]) } else { format!("({})", dims.join(", ")) };
    let body: Vec<u8> = data.iter().flat_map(|v| v.to_le_bytes()).collect();
    npy_with_header(&format!("{{'descr': '<f8', 'fortran_order': False, 'shape': {shape_s}, }}"), &body)
}

/// A .npy version 1 file of this header dict (padded as numpy pads it) and data bytes, as they are
/// given: tests make damaged and hostile files with it.
pub fn npy_with_header(header: &str, body: &[u8]) -> Vec<u8> {
    let mut header = header.to_string();
    while !(10 + header.len() + 1).is_multiple_of(64) {
        header.push(' ');
    }
    header.push('\n');
    let mut out = b"\x93NUMPY\x01\x00".to_vec();
    out.extend_from_slice(&(header.len() as u16).to_le_bytes());
    out.extend_from_slice(header.as_bytes());
    out.extend_from_slice(body);
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_trip_f64() {
        let k = [300.0, 0.0, 320.0, 0.0, 310.0, 180.0, 0.0, 0.0, 1.0];
        let a = parse_npy(&to_npy_f64(&[3, 3], &k)).unwrap();
        assert_eq!(a.shape, vec![3, 3]);
        assert_eq!(a.data, k.to_vec());
    }

    #[test]
    fn float32_and_fortran_order() {
        // column-major [[1,2,3],[4,5,6]] = 1,4,2,5,3,6
        let body: Vec<u8> = [1f32, 4., 2., 5., 3., 6.].iter().flat_map(|v| v.to_le_bytes()).collect();
        let b = npy_with_header("{'descr': '<f4', 'fortran_order': True, 'shape': (2, 3), }", &body);
        let a = parse_npy(&b).unwrap();
        assert_eq!(a.data, vec![1., 2., 3., 4., 5., 6.]);
    }

    #[test]
    fn a_shape_whose_count_overflows_is_refused_not_wrapped() {
        // (2^63 + 1) x 2 wraps to 2 values in unchecked arithmetic: 16 bytes would pass the length
        // check, and the Fortran transpose would index past them.
        let big = (1u64 << 63) + 1;
        let b = npy_with_header(&format!("{{'descr': '<f8', 'fortran_order': True, 'shape': ({big}, 2), }}"), &[0u8; 16]);
        assert!(parse_npy(&b).unwrap_err().contains("more values than memory can"));
        // A count that fits but whose bytes do not.
        let b = npy_with_header(&format!("{{'descr': '<f8', 'fortran_order': False, 'shape': ({}, ), }}", usize::MAX / 4), &[0u8; 16]);
        assert!(parse_npy(&b).unwrap_err().contains("more bytes than memory can"));
    }

    #[test]
    fn bad_files_say_why() {
        assert!(parse_npy(b"hello world").unwrap_err().contains("magic"));
        let mut t = to_npy_f64(&[3, 3], &[1.0; 9]);
        t.truncate(t.len() - 8);
        assert!(parse_npy(&t).unwrap_err().contains("truncated"));
        let mut i = to_npy_f64(&[3, 3], &[1.0; 9]);
        let at = i.windows(3).position(|w| w == b"<f8").unwrap();
        i[at + 1] = b'c';
        assert!(parse_npy(&i).unwrap_err().contains("dtype"));
        // Integer tables (MANO's kintree_table) read as numbers.
        let mut k = to_npy_f64(&[2], &[0.0, 0.0]);
        let at = k.windows(3).position(|w| w == b"<f8").unwrap();
        k[at + 1] = b'i';
        let n = k.len();
        k[n - 16..n - 8].copy_from_slice(&(-1i64).to_le_bytes());
        k[n - 8..].copy_from_slice(&7i64.to_le_bytes());
        assert_eq!(parse_npy(&k).unwrap().data, vec![-1.0, 7.0]);
    }
}
