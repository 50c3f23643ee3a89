//! The one redaction layer: every message that can carry a server's text, or a secret, goes through
//! [`redact`] before it is printed or written.
//!
//! It masks the values [`register`]ed (the Hub token, from wherever it was read: `HF_TOKEN`,
//! `HF_TOKEN_PATH`, `$HF_HOME/token`), any `Authorization:` header value, any `Bearer <credential>`,
//! and anything shaped like a Hugging Face token (`hf_` and 8 or more letters or digits), so a token in
//! a form nobody registered still does not print when a proxy echoes the request. A registered value is
//! masked percent-encoded too (as a redirect's `Location` carries it), and so are a URL's user
//! information (`http://alice:pw@host` prints as `http://***@host`) and the values of its `token`,
//! `access_token`, `password` and `key` query parameters.

use std::sync::{Mutex, OnceLock};

/// What a masked value is replaced by.
pub const MASK: &str = "***";
/// The largest token file read (`HF_TOKEN_PATH`, `$HF_HOME/token`).
pub const TOKEN_FILE_MAX: u64 = 64 << 10;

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

/// The token from each standard place, in hf-hub's order (`HF_TOKEN`, the file `HF_TOKEN_PATH` names,
/// `$HF_HOME/token`), trimmed; a file is read only if it is a regular file of at most
/// [`TOKEN_FILE_MAX`] bytes (a FIFO or `/dev/zero` is not read).
fn token_candidates(hf_home: &std::path::Path) -> impl Iterator<Item = String> {
    let small = |p: &std::path::Path| crate::util::fs::read_bounded(p, TOKEN_FILE_MAX).ok().and_then(|b| String::from_utf8(b).ok());
    std::iter::once(std::env::var("HF_TOKEN").ok())
        .chain(token_files(hf_home).map(move |p| small(&p)))
        .flatten()
        .map(|t| t.trim().to_owned())
        .filter(|t| !t.is_empty())
}

/// The token files, in hf-hub's order: the one `HF_TOKEN_PATH` names, then `$HF_HOME/token`.
fn token_files(hf_home: &std::path::Path) -> impl Iterator<Item = std::path::PathBuf> {
    [std::env::var_os("HF_TOKEN_PATH").map(std::path::PathBuf::from), Some(hf_home.join("token"))].into_iter().flatten()
}

/// The first token file (`HF_TOKEN_PATH`'s, `$HF_HOME/token`) that is there but is not read, and why:
/// not a regular file, past [`TOKEN_FILE_MAX`], not UTF-8 (what a "no token" message names).
pub fn refused_token_file(hf_home: &std::path::Path) -> Option<(std::path::PathBuf, String)> {
    token_files(hf_home).find_map(|p| match crate::util::fs::read_bounded(&p, TOKEN_FILE_MAX) {
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => None,
        Err(e) => Some((p, e.to_string())),
        Ok(b) => String::from_utf8(b).is_err().then(|| (p, "it is not UTF-8 text".to_owned())),
    })
}

/// The Hub token from each standard place, registered; returns whether any was found. Values are
/// never returned.
pub fn register_hub_tokens(hf_home: &std::path::Path) -> bool {
    let mut found = false;
    for t in token_candidates(hf_home) {
        register(&t);
        found = true;
    }
    found
}

/// hf-hub's switch for its own token resolution.
const IMPLICIT_TOKEN_SWITCH: &str = "HF_HUB_DISABLE_IMPLICIT_TOKEN";
static IMPLICIT_TOKEN_DISABLED: OnceLock<bool> = OnceLock::new();

/// Makes egohafl the one reader of the token files: notes whether the user turned implicit tokens off
/// (`HF_HUB_DISABLE_IMPLICIT_TOKEN`), then turns hf-hub's own resolution off (it reads `HF_TOKEN_PATH`
/// and `$HF_HOME/token` whole, whatever they are: `/dev/zero` until memory runs out, a FIFO forever).
/// egohafl reads them with a cap ([`hub_token`]) and hands the token to the client. Call first in
/// `main`, before any thread starts.
pub fn own_token_resolution() {
    let off = std::env::var_os(IMPLICIT_TOKEN_SWITCH).is_some_and(|v| !v.is_empty());
    let _ = IMPLICIT_TOKEN_DISABLED.set(off);
    std::env::set_var(IMPLICIT_TOKEN_SWITCH, "1");
}

/// The Hub token, in hf-hub's order (`HF_TOKEN`, the file `HF_TOKEN_PATH` names, `$HF_HOME/token`),
/// each file read only if it is a regular file of at most [`TOKEN_FILE_MAX`] bytes; registered with
/// the redaction layer. `None` where the user turned implicit tokens off.
pub fn hub_token(hf_home: &std::path::Path) -> Option<String> {
    if IMPLICIT_TOKEN_DISABLED.get().copied().unwrap_or(false) {
        return None;
    }
    let token = token_candidates(hf_home).next()?;
    register(&token);
    Some(token)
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

/// `s` percent-encoded as a URL component (every byte but the unreserved ones), upper- and lower-case hex.
fn percent_encoded(s: &str) -> [String; 2] {
    let enc = |upper: bool| {
        s.bytes()
            .map(|b| match b {
                b'A'..=b'Z' | b'a'..=b'z' | b'0'..=b'9' | b'-' | b'.' | b'_' | b'~' => (b as char).to_string(),
                _ if upper => format!("%{b:02X}"),
                _ => format!("%{b:02x}"),
            })
            .collect::<String>()
    };
    [enc(true), enc(false)]
}

/// A URL's user information (`scheme://user:password@host`) masked: `scheme://***@host`.
fn mask_userinfo(text: &str) -> String {
    let mut out = String::with_capacity(text.len());
    let mut rest = text;
    while let Some(i) = rest.find("://") {
        out.push_str(&rest[..i + 3]);
        let tail = &rest[i + 3..];
        let authority =
            tail.find(|c: char| matches!(c, '/' | '?' | '#' | '"' | '\'' | '<' | '>') || c.is_whitespace()).unwrap_or(tail.len());
        match tail[..authority].rfind('@') {
            Some(at) => {
                out.push_str(MASK);
                out.push_str(&tail[at..authority]);
            }
            None => out.push_str(&tail[..authority]),
        }
        rest = &tail[authority..];
    }
    out.push_str(rest);
    out
}

/// The values of credential-named query parameters masked (`?token=...`, `&access_token=...`).
fn mask_query_credentials(text: &str) -> String {
    let mut out = text.to_owned();
    for name in ["token=", "access_token=", "password=", "key="] {
        let mut next = String::with_capacity(out.len());
        let mut rest = out.as_str();
        while let Some(i) = rest.find(name) {
            let at_param = i > 0 && matches!(rest.as_bytes()[i - 1], b'?' | b'&' | b';');
            next.push_str(&rest[..i + name.len()]);
            let tail = &rest[i + name.len()..];
            let n = tail.find(|c: char| matches!(c, '&' | '#' | '"' | '\'' | ';') || c.is_whitespace()).unwrap_or(tail.len());
            next.push_str(if at_param && n > 0 { MASK } else { &tail[..n] });
            rest = &tail[n..];
        }
        next.push_str(rest);
        out = next;
    }
    out
}

/// The message with every secret masked.
pub fn redact(message: &str) -> String {
    let mut out = message.to_owned();
    for s in registry().lock().unwrap_or_else(|p| p.into_inner()).iter() {
        out = out.replace(s.as_str(), MASK);
        for e in percent_encoded(s) {
            out = out.replace(e.as_str(), MASK);
        }
    }
    let out = mask_query_credentials(&mask_userinfo(&out));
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

    #[test]
    fn credentials_in_urls_are_masked_in_every_form() {
        register("probe/url+secret=42");
        assert_eq!(redact("redirected to https://hub/x?t=probe%2Furl%2Bsecret%3D42"), "redirected to https://hub/x?t=***");
        assert_eq!(redact("at http://hub/probe%2furl%2bsecret%3d42/"), "at http://hub/***/");
        assert_eq!(redact("cannot reach http://alice:pw@127.0.0.1:9/api (refused)"), "cannot reach http://***@127.0.0.1:9/api (refused)");
        assert_eq!(redact("\"https://bob@hub.example\""), "\"https://***@hub.example\"");
        assert_eq!(redact("GET https://hub/api?token=abc&x=1#f"), "GET https://hub/api?token=***&x=1#f");
        assert_eq!(redact("https://hub/a?access_token=abc"), "https://hub/a?access_token=***");
        assert_eq!(redact("no @ here: https://hub/a/b and mail a@b.c"), "no @ here: https://hub/a/b and mail a@b.c");
        assert_eq!(redact("my token= is a word"), "my token= is a word");
    }
}
