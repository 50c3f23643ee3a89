//! error: an error and its causes as one line. Every error type of egohafl says its own part only and
//! returns its cause as `source()` (never both), so text is made here, where a problem is reported
//! (`failures.jsonl`, the summary, `main`'s message): each cause once, outermost first, joined by `: `.

/// `error: cause: cause's cause ...`.
pub fn chain(e: &(dyn std::error::Error + 'static)) -> String {
    let mut out = e.to_string();
    let mut next = e.source();
    while let Some(cause) = next {
        out.push_str(": ");
        out.push_str(&cause.to_string());
        next = cause.source();
    }
    out
}

#[cfg(test)]
mod tests {
    #[test]
    fn each_cause_is_said_once_outermost_first() {
        let io = std::io::Error::new(std::io::ErrorKind::NotFound, "No such file or directory");
        let e = crate::config::ConfigError::Read { path: "c.toml".into(), source: io };
        assert_eq!(e.to_string(), "cannot read config c.toml", "the message is its own part only");
        assert_eq!(super::chain(&e), "cannot read config c.toml: No such file or directory");
    }
}
