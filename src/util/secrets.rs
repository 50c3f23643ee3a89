//! The one redaction layer: every message that can carry a server's text, or a secret, goes through
//! [`redact`] before it is printed or written.
//!
//! It masks the values [`register`]ed (the Hub token, from wherever it was read: `HF_TOKEN`,
//! `HF_TOKEN_PATH`, `$HF_HOME/token`), any `Authorization:` header value, any `Bearer <credential>`,
//! and anything shaped like a Hugging Face token (`hf_` and 8 or more letters or digits), so a token in
//! a form nobody registered still does not print when a proxy echoes the request.

use std::sync::{Mutex, OnceLock};

/// What a masked value is replaced by.
pub const MASK: &str = "***";

fn registry() -> &'static Mutex<Vec<String>> {
    static R: OnceLock<Mutex<Vec<String>>> = OnceLock::new();
    R.get_or_init(|| Mutex::new(Vec::new()))
}

/// Registers a secret; every later [`redact`] masks it wherever it appears (surrounding whitespace
/// ignored; empty values ignored).
pub fn register(secret: &str) {
    let s = secret.trim();
    if s.is_empty() {
        return;
    }
    let mut r = registry().lock().unwrap_or_else(|p| p.into_inner());
    if !r.iter().any(|x| x == s) {
        r.push(s.to_owned());
        // Longest first, so a secret holding another is masked whole.
        r.sort_by_key(|x| std::cmp::Reverse(x.len()));
    }
}

/// The Hub token from each standard place (`HF_TOKEN`, the file `HF_TOKEN_PATH` names,
/// `$HF_HOME/token`), registered; returns whether any was found. Values are never returned.
pub fn register_hub_tokens(hf_home: &std::path::Path) -> bool {
    let mut found = false;
    let mut take = |v: Option<String>| {
        if let Some(v) = v.filter(|v| !v.trim().is_empty()) {
            register(&v);
            found = true;
        }
    };
    take(std::env::var("HF_TOKEN").ok());
    take(std::env::var("HF_TOKEN_PATH").ok().and_then(|p| std::fs::read_to_string(p).ok()));
    take(std::fs::read_to_string(hf_home.join("token")).ok());
    found
}

/// Where a credential after `Authorization:` or `Bearer` ends: at a quote, a comma, a closing bracket,
/// a line end or the text's end (header values may hold spaces: `Basic abc`).
fn credential_end(s: &str, stop_at_space: bool) -> usize {
    s.find(|c: char| matches!(c, '"' | '\'' | ',' | '}' | ']' | ')' | '\n' | '\r') || (stop_at_space && c.is_whitespace()))
        .unwrap_or(s.len())
}

/// Masks whatever follows each (case-insensitive) `marker` up to [`credential_end`]: for a header
/// name, once a `:` or `=` follows it (a closing quote between, as a dict's repr writes it); for
/// `bearer`, once whitespace does.
fn mask_after(text: &str, marker: &str, header: bool) -> String {
    let lower = text.to_ascii_lowercase();
    let mut out = String::with_capacity(text.len());
    let mut at = 0;
    while let Some(i) = lower[at..].find(marker) {
        let start = at + i + marker.len();
        out.push_str(&text[at..start]);
        let rest = &text[start..];
        let lead = if header {
            let q = rest.len() - rest.trim_start_matches(['"', '\'']).len();
            let after = &rest[q..];
            let sep = after.len() - after.trim_start_matches([' ', '\t']).len();
            if !after[sep..].starts_with([':', '=']) {
                at = start;
                continue;
            }
            let rest2 = &after[sep + 1..];
            q + sep + 1 + (rest2.len() - rest2.trim_start_matches([' ', '\t', '"', '\'']).len())
        } else {
            let n = rest.len() - rest.trim_start_matches([' ', '\t']).len();
            if n == 0 {
                at = start;
                continue;
            }
            n
        };
        out.push_str(&rest[..lead]);
        let n = credential_end(&rest[lead..], !header);
        // After `bearer`, a word of 1-3 characters is prose ("a bearer of"); a registered secret that
        // short is masked by the registry.
        if n >= if header { 1 } else { 4 } {
            out.push_str(MASK);
        } else {
            out.push_str(&rest[lead..lead + n]);
        }
        at = start + lead + n;
    }
    out.push_str(&text[at..]);
    out
}

/// `hf_` followed by 8 or more letters or digits, masked.
fn mask_hf_shaped(message: &str) -> String {
    let mut out = String::with_capacity(message.len());
    let mut rest = message;
    while let Some(i) = rest.find("hf_") {
        out.push_str(&rest[..i]);
        let tail = &rest[i + 3..];
        let n = tail.find(|c: char| !c.is_ascii_alphanumeric() && c != '_').unwrap_or(tail.len());
        if n >= 8 {
            out.push_str("hf_");
            out.push_str(MASK);
        } else {
            out.push_str(&rest[i..i + 3 + n]);
        }
        rest = &tail[n..];
    }
    out.push_str(rest);
    out
}

/// The message with every secret masked.
pub fn redact(message: &str) -> String {
    let mut out = message.to_owned();
    for s in registry().lock().unwrap_or_else(|p| p.into_inner()).iter() {
        out = out.replace(s.as_str(), MASK);
    }
    let out = mask_after(&out, "authorization", true);
    let out = mask_after(&out, "bearer", false);
    mask_hf_shaped(&out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn registered_headers_bearers_and_hf_shapes_are_masked() {
        register("  probe_private_endpoint_token_123\n");
        let m = redact("request had probe_private_endpoint_token_123 in it");
        assert_eq!(m, "request had *** in it");
        assert_eq!(redact("{\"error\": \"request had Bearer abcd\"}"), "{\"error\": \"request had Bearer ***\"}");
        assert_eq!(redact("Authorization: Basic dXNlcjpw\nnext"), "Authorization: ***\nnext");
        assert_eq!(redact("'authorization': 'tok'"), "'authorization': '***'");
        assert_eq!(redact("token hf_abcdefgh12 and hf_short"), "token hf_*** and hf_short");
        assert_eq!(redact("hf_egohafl_test_SECRET_7f3a9c."), "hf_***.");
        assert_eq!(redact("nothing here"), "nothing here");
        assert_eq!(redact("authorization failed; a bearer of news"), "authorization failed; a bearer of news");
        register("");
        assert_eq!(redact("a b"), "a b");
    }
}
