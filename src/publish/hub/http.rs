//! http: the requests egohafl makes to the Hub itself, where the Hub's word sets a size or a next
//! address: the `data/` tree listing (paginated by `Link: rel="next"`) and the ranged read of a shard's
//! footer. Every request has a connect and a read timeout; the listing follows a `next` only on the
//! endpoint's own origin (scheme, host, port), never the same address twice and at most
//! [`MAX_PAGES`] pages, so the token never travels to another host and a listing always ends; a
//! footer read takes at most the bytes asked for, whatever the Hub sends. Redirects (a file served
//! from a CDN) are followed by `reqwest`, which drops `Authorization` when the origin changes. The
//! same client (timeouts, redirect rule) is handed to `hf-hub` for its own requests.

use hf_hub::repository::RepoTreeEntry;
use std::time::Duration;

/// How long a connection may take to open.
pub const CONNECT_TIMEOUT: Duration = Duration::from_secs(10);
/// How long a response may go without a byte arriving, unless `upload --timeout` says otherwise.
pub const READ_TIMEOUT: Duration = Duration::from_secs(60);
/// The most pages a listing may have (the Hub's pages hold 1,000 entries: a million files).
pub const MAX_PAGES: usize = 1000;
/// The most bytes one listing page may hold.
pub const MAX_PAGE_BYTES: usize = 64 << 20;

/// Why a request to the Hub failed (the message is redacted by the caller).
#[derive(Debug, thiserror::Error)]
pub enum HttpError {
    #[error("{url}: {message}")]
    Failed { url: String, message: String },
    #[error("{url} answered HTTP {status}")]
    Status { url: String, status: u16 },
    #[error("the listing's next page is {next}, not on the endpoint's host: not followed (the token is sent to the endpoint only)")]
    ForeignNext { next: String },
    #[error("the listing's next page is {next}, a page it already gave: not followed (a listing that never ends)")]
    RepeatedNext { next: String },
    #[error("the listing has more than {MAX_PAGES} pages: stopped")]
    TooManyPages,
    #[error("{url} sent more than the {max} bytes asked for")]
    TooLong { url: String, max: usize },
}

impl HttpError {
    /// "Not found" (a repo or revision without `data/`), from the status alone.
    pub fn is_not_found(&self) -> bool {
        matches!(self, HttpError::Status { status: 404, .. })
    }
}

/// The client every Hub request goes through: connect and read timeouts, at most 10 redirects.
pub fn client(read_timeout: Duration) -> Result<reqwest::Client, String> {
    reqwest::Client::builder()
        .user_agent(format!("egohafl/{}; hf-hub/1.0.0", env!("CARGO_PKG_VERSION")))
        .connect_timeout(CONNECT_TIMEOUT)
        .read_timeout(read_timeout)
        .redirect(reqwest::redirect::Policy::limited(10))
        .build()
        .map_err(|e| e.to_string())
}

/// What a request needs: the client, the endpoint, the token, the retries.
pub struct Hub<'a> {
    pub http: &'a reqwest::Client,
    pub endpoint: &'a str,
    pub token: Option<&'a str>,
}

fn same_origin(a: &reqwest::Url, b: &reqwest::Url) -> bool {
    a.scheme() == b.scheme() && a.host_str() == b.host_str() && a.port_or_known_default() == b.port_or_known_default()
}

impl Hub<'_> {
    fn url(&self, segments: &[&str]) -> Result<reqwest::Url, HttpError> {
        let bad = |m: String| HttpError::Failed { url: self.endpoint.to_owned(), message: m };
        let mut u = reqwest::Url::parse(self.endpoint).map_err(|e| bad(e.to_string()))?;
        u.path_segments_mut().map_err(|_| bad("not a base URL".into()))?.pop_if_empty().extend(segments);
        Ok(u)
    }

    /// GET `url` (with `range`), retried as `hf-hub` retries: a connection error, a timeout, 429 or 5xx.
    async fn get(&self, url: &reqwest::Url, range: Option<String>) -> Result<reqwest::Response, HttpError> {
        let mut attempt = 0;
        loop {
            let mut req = self.http.get(url.clone());
            if let Some(t) = self.token {
                req = req.bearer_auth(t);
            }
            if let Some(r) = &range {
                req = req.header(reqwest::header::RANGE, r);
            }
            let transient = match req.send().await {
                Ok(r) if r.status().is_success() => return Ok(r),
                Ok(r) if r.status().as_u16() == 429 || r.status().is_server_error() => {
                    HttpError::Status { url: url.to_string(), status: r.status().as_u16() }
                }
                Ok(r) => return Err(HttpError::Status { url: url.to_string(), status: r.status().as_u16() }),
                Err(e) if e.is_connect() || e.is_timeout() => {
                    HttpError::Failed { url: url.to_string(), message: crate::util::error::chain(&e) }
                }
                Err(e) => return Err(HttpError::Failed { url: url.to_string(), message: crate::util::error::chain(&e) }),
            };
            if attempt >= super::HUB_RETRIES {
                return Err(transient);
            }
            attempt += 1;
            tokio::time::sleep(super::HUB_RETRY_BASE_DELAY * 2u32.pow(attempt as u32)).await;
        }
    }

    /// A response's body, refused past `max` bytes (read as it arrives, never more than that held).
    async fn body(url: &reqwest::Url, mut r: reqwest::Response, max: usize) -> Result<Vec<u8>, HttpError> {
        let failed = |e: reqwest::Error| HttpError::Failed { url: url.to_string(), message: crate::util::error::chain(&e) };
        let mut out = Vec::new();
        while let Some(chunk) = r.chunk().await.map_err(failed)? {
            if out.len() + chunk.len() > max {
                return Err(HttpError::TooLong { url: url.to_string(), max });
            }
            out.extend_from_slice(&chunk);
        }
        Ok(out)
    }

    /// Every entry under `path` of a dataset repo (recursive), page by page.
    pub async fn list_tree(&self, repo: &str, revision: &str, path: &str) -> Result<Vec<RepoTreeEntry>, HttpError> {
        let (owner, name) = repo.split_once('/').unwrap_or((repo, ""));
        let mut segments = vec!["api", "datasets", owner, name, "tree", revision];
        segments.extend(path.split('/').filter(|s| !s.is_empty()));
        let first = self.url(&segments)?;
        let mut next = Some({
            let mut u = first.clone();
            u.query_pairs_mut().append_pair("recursive", "true").append_pair("expand", "false");
            u
        });
        let mut seen = std::collections::HashSet::new();
        let mut out = Vec::new();
        while let Some(url) = next.take() {
            if !same_origin(&url, &first) {
                return Err(HttpError::ForeignNext { next: url.to_string() });
            }
            if !seen.insert(url.to_string()) {
                return Err(HttpError::RepeatedNext { next: url.to_string() });
            }
            if seen.len() > MAX_PAGES {
                return Err(HttpError::TooManyPages);
            }
            let r = self.get(&url, None).await?;
            next = next_link(r.headers(), &url);
            let body = Self::body(&url, r, MAX_PAGE_BYTES).await?;
            let page: Vec<RepoTreeEntry> = serde_json::from_slice(&body)
                .map_err(|e| HttpError::Failed { url: url.to_string(), message: format!("not a tree listing: {e}") })?;
            out.extend(page);
        }
        Ok(out)
    }

    /// The last `n` bytes of a dataset repo's file of `size` bytes (a ranged read; at most `n` taken).
    pub async fn tail(&self, repo: &str, revision: &str, path: &str, size: u64, n: u64) -> Result<Vec<u8>, HttpError> {
        let (owner, name) = repo.split_once('/').unwrap_or((repo, ""));
        let mut segments = vec!["datasets", owner, name, "resolve", revision];
        segments.extend(path.split('/'));
        let url = self.url(&segments)?;
        let start = size.saturating_sub(n);
        let r = self.get(&url, Some(format!("bytes={start}-{}", size.saturating_sub(1)))).await?;
        // A Hub that ignores the range and sends the whole file is cut off at the bytes asked for.
        Self::body(&url, r, n as usize).await
    }
}

/// The `rel="next"` address of a `Link` header, resolved against the page's own address.
fn next_link(h: &reqwest::header::HeaderMap, base: &reqwest::Url) -> Option<reqwest::Url> {
    let link = h.get(reqwest::header::LINK)?.to_str().ok()?;
    link.split(',').find_map(|part| {
        let (target, params) = part.trim().split_once(';')?;
        let target = target.trim().strip_prefix('<')?.strip_suffix('>')?;
        params.split(';').any(|p| matches!(p.trim(), "rel=\"next\"" | "rel=next")).then(|| base.join(target).ok())?
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_next_link_is_read_and_resolved() {
        let base = reqwest::Url::parse("http://127.0.0.1:1/api/datasets/a/b/tree/main/data?recursive=true").unwrap();
        let mut h = reqwest::header::HeaderMap::new();
        h.insert(reqwest::header::LINK, "<http://x/prev>; rel=\"prev\", </api/next?cursor=2>; rel=\"next\"".parse().unwrap());
        assert_eq!(next_link(&h, &base).unwrap().as_str(), "http://127.0.0.1:1/api/next?cursor=2");
        h.insert(reqwest::header::LINK, "<http://x/prev>; rel=\"prev\"".parse().unwrap());
        assert_eq!(next_link(&h, &base), None);
        let other = reqwest::Url::parse("http://127.0.0.1:2/api").unwrap();
        assert!(!same_origin(&base, &other) && same_origin(&base, &base.join("/x").unwrap()));
    }
}
