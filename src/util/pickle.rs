//! A small Python pickle (protocol 2) emitter for what SFHand's loader reads: lists, dicts with string
//! keys, and numpy arrays (float32, bool), written the way numpy pickles them
//! (`numpy.core.multiarray._reconstruct` + `__setstate__`), so they load with numpy 1.x and 2.x (2.x
//! keeps `numpy.core` as an alias). Bytes are encoded as protocol 2 does: `_codecs.encode(text, 'latin1')`.

/// A value to pickle.
#[derive(Debug, Clone, PartialEq)]
pub enum Py {
    List(Vec<Py>),
    /// Keys in insertion order.
    Dict(Vec<(String, Py)>),
    /// A float32 ndarray: shape and C-ordered values.
    F32(Vec<usize>, Vec<f32>),
    /// A bool ndarray.
    Bool(Vec<usize>, Vec<bool>),
}

const PROTO: u8 = 0x80;
const GLOBAL: u8 = b'c';
const BININT1: u8 = b'K';
const BININT: u8 = b'J';
const BINUNICODE: u8 = b'X';
const SHORT_BINSTRING: u8 = b'U';
const NONE: u8 = b'N';
const NEWTRUE: u8 = 0x88;
const NEWFALSE: u8 = 0x89;
const TUPLE1: u8 = 0x85;
const TUPLE3: u8 = 0x87;
const MARK: u8 = b'(';
const TUPLE: u8 = b't';
const REDUCE: u8 = b'R';
const BUILD: u8 = b'b';
const EMPTY_LIST: u8 = b']';
const APPENDS: u8 = b'e';
const EMPTY_DICT: u8 = b'}';
const SETITEMS: u8 = b'u';
const STOP: u8 = b'.';

fn global(out: &mut Vec<u8>, module: &str, name: &str) {
    out.push(GLOBAL);
    out.extend_from_slice(module.as_bytes());
    out.push(b'\n');
    out.extend_from_slice(name.as_bytes());
    out.push(b'\n');
}

fn int(out: &mut Vec<u8>, v: i64) {
    if (0..256).contains(&v) {
        out.extend_from_slice(&[BININT1, v as u8]);
    } else {
        out.push(BININT);
        out.extend_from_slice(&(v as i32).to_le_bytes());
    }
}

fn unicode(out: &mut Vec<u8>, s: &str) {
    out.push(BINUNICODE);
    out.extend_from_slice(&(s.len() as u32).to_le_bytes());
    out.extend_from_slice(s.as_bytes());
}

fn short_str(out: &mut Vec<u8>, s: &str) {
    out.extend_from_slice(&[SHORT_BINSTRING, s.len() as u8]);
    out.extend_from_slice(s.as_bytes());
}

/// `bytes` as protocol 2 writes them: `_codecs.encode(bytes.decode('latin1'), 'latin1')`.
fn bytes(out: &mut Vec<u8>, b: &[u8]) {
    global(out, "_codecs", "encode");
    let text: String = b.iter().map(|&c| c as char).collect();
    unicode(out, &text);
    short_str(out, "latin1");
    out.extend_from_slice(&[0x86, REDUCE]); // TUPLE2, REDUCE
}

fn ndarray(out: &mut Vec<u8>, shape: &[usize], descr: &str, data: &[u8]) {
    global(out, "numpy.core.multiarray", "_reconstruct");
    global(out, "numpy", "ndarray");
    int(out, 0);
    out.push(TUPLE1);
    short_str(out, "b");
    out.extend_from_slice(&[TUPLE3, REDUCE]);
    // __setstate__((1, shape, dtype, is_fortran, data))
    out.push(MARK);
    int(out, 1);
    out.push(MARK);
    for &d in shape {
        int(out, d as i64);
    }
    out.push(TUPLE);
    global(out, "numpy", "dtype");
    short_str(out, descr);
    out.extend_from_slice(&[NEWFALSE, NEWTRUE, TUPLE3, REDUCE]);
    // dtype state: (3, byte order, None, None, None, -1, -1, 0)
    out.push(MARK);
    int(out, 3);
    short_str(out, if descr == "b1" { "|" } else { "<" });
    out.extend_from_slice(&[NONE, NONE, NONE]);
    int(out, -1);
    int(out, -1);
    int(out, 0);
    out.extend_from_slice(&[TUPLE, BUILD]);
    out.push(NEWFALSE);
    bytes(out, data);
    out.extend_from_slice(&[TUPLE, BUILD]);
}

fn value(out: &mut Vec<u8>, v: &Py) {
    match v {
        Py::List(items) => {
            out.push(EMPTY_LIST);
            if !items.is_empty() {
                out.push(MARK);
                for i in items {
                    value(out, i);
                }
                out.push(APPENDS);
            }
        }
        Py::Dict(items) => {
            out.push(EMPTY_DICT);
            if !items.is_empty() {
                out.push(MARK);
                for (k, v) in items {
                    unicode(out, k);
                    value(out, v);
                }
                out.push(SETITEMS);
            }
        }
        Py::F32(shape, data) => {
            let raw: Vec<u8> = data.iter().flat_map(|x| x.to_le_bytes()).collect();
            ndarray(out, shape, "f4", &raw);
        }
        Py::Bool(shape, data) => {
            let raw: Vec<u8> = data.iter().map(|&b| b as u8).collect();
            ndarray(out, shape, "b1", &raw);
        }
    }
}

/// The pickle of `v` (protocol 2).
pub fn dumps(v: &Py) -> Vec<u8> {
    let mut out = vec![PROTO, 2];
    value(&mut out, v);
    out.push(STOP);
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn starts_with_protocol_2_and_ends_with_stop() {
        let p = dumps(&Py::List(vec![Py::Dict(vec![]), Py::Dict(vec![("x".into(), Py::F32(vec![2], vec![1.0, 2.0]))])]));
        assert_eq!(&p[..2], &[0x80, 2]);
        assert_eq!(*p.last().unwrap(), b'.');
        assert!(p.windows(21).any(|w| w == b"numpy.core.multiarray"));
    }
}
