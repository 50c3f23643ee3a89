"""A loopback stand-in for the Hugging Face Hub (and its Xet CAS), for the upload tests: the real Hub is
unreachable here. Extends shared/hub/loopback_hub.py with what an incremental uploader needs, each route
checked against the real `huggingface_hub` client too: repository creation, a persistent file tree per
repo and revision (filled by commits), `paths-info` and `tree` listings, `repo_info`, and ranged downloads
(`resolve`, with `Range: bytes=a-b | a- | -n`, answering `X-Repo-Commit` and `ETag` as the Hub does) of
the files whose bytes it holds: those sent inline (`MODE=regular`) and, in `MODE=xet`, those the client
uploaded as xorbs: each shard it is sent names files by the xorb chunks they are made of, and the stand-in
rebuilds each file from its xorbs (chunks LZ4 or byte-grouped LZ4, as xet-core writes them) and keeps
it under its sha256, so `resolve` serves a Xet-backed file as the real Hub does (through its CAS bridge).
In `basic` mode bytes are not held and `resolve` answers 404.

Faults for the tests: while STORE/fail-ROUTE exists (ROUTE = tree or paths-info), that route answers
500 with a body that echoes the request's Authorization header, as a careless proxy might; while
STORE/garble-resolve exists, `resolve` serves every file's bytes reversed (a Hub file whose rows cannot
be read). The faults of a hostile Hub, each while its file STORE/NAME exists: `tree-pages` (the tree
listing answers one entry a page, each page's `Link: rel="next"` naming the next, as the real Hub pages),
`tree-next` (every tree page's `next` is the file's text, a URL, or the page itself when it says
`self`), `stall` (the route the file names, `tree` or `paths-info`, waits 100 s before it answers; with
`-body` appended it sends its headers and 10 bytes of a longer body, then waits), `resolve-redirect`
(`resolve` answers 302 to the file's text, a base URL, followed by the request's path: another host).
Env: PORT (default 18080), MODE = xet | basic | regular, LOG (request log), STORE (bodies and tree.json),
SLOW_XORB (seconds to wait before answering each xorb upload, so a test can kill a client mid-upload).
Binds 127.0.0.1 only.
"""
import base64
import hashlib
import json
import os
import re
import threading
import time
import urllib.parse
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer

MODE = os.environ.get("MODE", "xet")
PORT = int(os.environ.get("PORT", "18080"))
STORE = os.environ.get("STORE", "hub-store")
SLOW_XORB = float(os.environ.get("SLOW_XORB", "0"))
os.makedirs(STORE, exist_ok=True)
LOG = open(os.environ.get("LOG", os.path.join(STORE, "requests.log")), "a")
TREE_PATH = os.path.join(STORE, "tree.json")
LOCK = threading.Lock()
TREE = json.load(open(TREE_PATH)) if os.path.exists(TREE_PATH) else {"repos": {}, "commits": []}


def fault(name):
    """The text of the fault file STORE/name, or None while it does not exist."""
    p = os.path.join(STORE, name)
    return open(p).read().strip() if os.path.exists(p) else None


def save():
    tmp = TREE_PATH + ".tmp"
    with open(tmp, "w") as f:
        json.dump(TREE, f, indent=1, sort_keys=True)
    os.replace(tmp, TREE_PATH)


def keep_blob(raw):
    """Keeps a file's bytes under their sha256; returns it."""
    sha = hashlib.sha256(raw).hexdigest()
    os.makedirs(os.path.join(STORE, "blobs"), exist_ok=True)
    path = os.path.join(STORE, "blobs", sha)
    if not os.path.exists(path):
        with open(path + ".tmp", "wb") as out:
            out.write(raw)
        os.replace(path + ".tmp", path)
    return sha


def xet_hex(raw32):
    """A Xet hash as xet-core prints it: each of its four little-endian u64s as 16 hex digits."""
    return "".join("%016x" % int.from_bytes(raw32[i : i + 8], "little") for i in range(0, 32, 8))


def xorb_chunks(data):
    """The chunks of a serialized xorb, decompressed: 8-byte headers (version, compressed length (3 bytes
    LE), scheme, uncompressed length (3 bytes LE)), up to the `XETBLOB` footer."""
    import lz4.frame

    chunks, at = [], 0
    while at + 8 <= len(data) and data[at : at + 7] != b"XETBLOB":
        clen = int.from_bytes(data[at + 1 : at + 4], "little")
        scheme = data[at + 4]
        ulen = int.from_bytes(data[at + 5 : at + 8], "little")
        body = data[at + 8 : at + 8 + clen]
        at += 8 + clen
        if scheme == 0:
            raw = body
        elif scheme in (1, 2):
            raw = lz4.frame.decompress(body)
            if scheme == 2:  # byte grouping: 4 groups, byte j of every 4 in group j
                n, out, off = len(raw), bytearray(len(raw)), 0
                for j in range(4):
                    size = n // 4 + (1 if n % 4 > j else 0)
                    out[j::4] = raw[off : off + size]
                    off += size
                raw = bytes(out)
        else:
            raise ValueError(f"chunk compression scheme {scheme}")
        if len(raw) != ulen:
            raise ValueError("chunk length mismatch")
        chunks.append(raw)
    return chunks


def shard_files(data):
    """The files a Xet shard describes: [(segments)], each segment (xorb hex, chunk start, chunk end)."""
    footer_size = int.from_bytes(data[40:48], "little")
    footer = data[len(data) - footer_size :]
    at = int.from_bytes(footer[8:16], "little")  # file_info_offset, after the footer's version
    files = []
    while at + 48 <= len(data):
        file_hash, flags, n = data[at : at + 32], int.from_bytes(data[at + 32 : at + 36], "little"), int.from_bytes(data[at + 36 : at + 40], "little")
        at += 48
        if file_hash == b"\xff" * 32:
            break
        segs = []
        for _ in range(n):
            e = data[at : at + 48]
            segs.append((xet_hex(e[:32]), int.from_bytes(e[40:44], "little"), int.from_bytes(e[44:48], "little")))
            at += 48
        at += 48 * n * (1 if flags & (1 << 31) else 0) + (48 if flags & (1 << 30) else 0)
        files.append(segs)
    return files


def keep_shard_files(data):
    """Rebuilds and keeps every file of a shard whose xorbs the stand-in holds."""
    for segs in shard_files(data):
        try:
            raw = b"".join(b"".join(xorb_chunks(open(f"{STORE}/xorb_{x}", "rb").read())[a:b]) for x, a, b in segs)
        except (OSError, ValueError) as e:
            LOG.write(f"  XET file not rebuilt: {e}\n")
            continue
        keep_blob(raw)


def git_oid(raw):
    return hashlib.sha1(b"blob %d\0" % len(raw) + raw).hexdigest()


def entry(path, f):
    e = {"type": "file", "path": path, "size": f["size"], "oid": f["oid"]}
    if f.get("lfs"):
        e["lfs"] = {"oid": f["sha256"], "sha256": f["sha256"], "size": f["size"], "pointerSize": 134}
    return e


class H(BaseHTTPRequestHandler):
    protocol_version = "HTTP/1.1"

    def log_message(self, *a):
        pass

    def _body(self):
        n = int(self.headers.get("Content-Length") or 0)
        if n:
            return self.rfile.read(n)
        if self.headers.get("Transfer-Encoding", "").lower() == "chunked":
            out = b""
            while True:
                sz = int(self.rfile.readline().strip(), 16)
                if sz == 0:
                    self.rfile.readline()
                    break
                out += self.rfile.read(sz)
                self.rfile.readline()
            return out
        return b""

    def _send(self, code, obj=None, ctype="application/json", extra=None, length=None):
        data = b"" if obj is None else (obj if isinstance(obj, bytes) else json.dumps(obj).encode())
        self.send_response(code)
        for k, v in (extra or {}).items():
            self.send_header(k, v)
        self.send_header("Content-Type", ctype)
        self.send_header("Content-Length", str(len(data) if length is None else length))
        self.end_headers()
        self.wfile.write(data)

    def files(self, repo, rev):
        revs = TREE["repos"].get(repo, {}).get("revs", {})
        # A commit id (what `repo_info` gives as `sha`) reads the branch: the stand-in keeps no history.
        if rev not in revs and re.fullmatch(r"[0-9a-f]{40}", rev):
            rev = "main"
        return revs.get(rev, {})

    @staticmethod
    def commit_of(fs):
        """The revision's commit id: a function of its files (the stand-in keeps no history)."""
        return hashlib.sha1(json.dumps(sorted(fs.items())).encode()).hexdigest()

    def resolve(self, f, method, commit):
        blob = f and os.path.join(STORE, "blobs", f["sha256"])
        if not blob or not os.path.exists(blob):
            return self._send(404, {"error": "Entry not found"})
        raw = open(blob, "rb").read()
        if os.path.exists(os.path.join(STORE, "garble-resolve")):
            raw = raw[::-1]
        extra = {"X-Repo-Commit": commit, "ETag": f'"{f["sha256"] if f.get("lfs") else f["oid"]}"', "Accept-Ranges": "bytes"}
        rng = re.match(r"^bytes=(\d*)-(\d*)$", self.headers.get("Range", ""))
        if not rng or rng.groups() == ("", ""):
            return self._send(200, b"" if method == "HEAD" else raw, "application/octet-stream", extra, len(raw))
        a, b = rng.groups()
        start, end = (max(len(raw) - int(b), 0), len(raw) - 1) if a == "" else (int(a), min(int(b or len(raw) - 1), len(raw) - 1))
        if start >= len(raw) or start > end:
            return self._send(416, {"error": "Range not satisfiable"})
        part = raw[start : end + 1]
        self.send_response(206)
        for k, v in extra.items():
            self.send_header(k, v)
        self.send_header("Content-Type", "application/octet-stream")
        self.send_header("Content-Range", f"bytes {start}-{end}/{len(raw)}")
        self.send_header("Content-Length", str(len(part)))
        self.end_headers()
        if method != "HEAD":
            self.wfile.write(part)

    def handle_any(self, method):
        body = self._body() if method in ("POST", "PUT") else b""
        p = self.path.split("?")[0]
        LOG.write(f"{method} {p} len={len(body)} auth={'Authorization' in self.headers}\n")
        LOG.flush()
        if p == "/api/validate-yaml" and method == "POST":
            return self._send(200, {"errors": [], "warnings": []})
        if p == "/api/repos/create" and method == "POST":
            req = json.loads(body)
            repo = f"{req.get('organization') or 'user'}/{req['name']}"
            with LOCK:
                if repo in TREE["repos"]:
                    return self._send(409, {"error": "You already created this dataset repo"})
                TREE["repos"][repo] = {"type": req.get("type", "dataset"), "private": bool(req.get("private")), "revs": {"main": {}}}
                save()
            return self._send(200, {"url": f"http://127.0.0.1:{PORT}/datasets/{repo}", "name": repo})
        stall = fault("stall")
        if stall and f"/{stall.removesuffix('-body')}/" in p:
            if stall.endswith("-body"):
                self.send_response(200)
                self.send_header("Content-Type", "application/json")
                self.send_header("Content-Length", "1000")
                self.end_headers()
                self.wfile.write(b"[         ")
                self.wfile.flush()
            time.sleep(100)
            return
        for route in ("tree", "paths-info"):
            if f"/{route}/" in p and os.path.exists(os.path.join(STORE, f"fail-{route}")):
                return self._send(500, {"error": f"internal error; request had {self.headers.get('Authorization')}"})
        m = re.match(r"^/api/(models|datasets|spaces)/([^/]+/[^/]+)/paths-info/([^/]+)$", p)
        if m and method == "POST":
            req = json.loads(body) if body else {}
            paths = req.get("paths", [])
            fs = self.files(m.group(2), m.group(3))
            return self._send(200, [entry(q, fs[q]) for q in paths if q in fs])
        m = re.match(r"^/api/(models|datasets|spaces)/([^/]+/[^/]+)/tree/([^/]+)(/(.*))?$", p)
        if m and method == "GET":
            if m.group(2) not in TREE["repos"]:
                return self._send(404, {"error": "Repository not found"})
            prefix = (m.group(5) or "").strip("/")
            fs = self.files(m.group(2), m.group(3))
            out = [entry(q, f) for q, f in sorted(fs.items()) if not prefix or q.startswith(prefix + "/")]
            link = {}
            if fault("tree-pages") is not None:
                q = urllib.parse.parse_qs(self.path.partition("?")[2])
                at = int(q.get("cursor", ["0"])[0])
                if at + 1 < len(out):
                    link = {"Link": f'<{p}?recursive=true&cursor={at + 1}>; rel="next"'}
                out = out[at : at + 1]
            nxt = fault("tree-next")
            if nxt is not None:
                link = {"Link": f'<{self.path if nxt == "self" else nxt}>; rel="next"'}
            return self._send(200, out, extra=link)
        m = re.match(r"^/api/(models|datasets|spaces)/([^/]+/[^/]+)(/revision/([^/]+))?$", p)
        if m and method == "GET":
            if m.group(2) not in TREE["repos"]:
                return self._send(404, {"error": "Repository not found"})
            fs = self.files(m.group(2), urllib.parse.unquote(m.group(4) or "main"))
            sha = self.commit_of(fs)
            return self._send(200, {"id": m.group(2), "sha": sha, "private": TREE["repos"][m.group(2)].get("private", False), "siblings": [{"rfilename": q} for q in sorted(fs)]})
        m = re.match(r"^/(datasets/|spaces/)?([^/]+/[^/]+)/resolve/([^/]+)/(.+)$", p)
        if m and method in ("GET", "HEAD"):
            away = fault("resolve-redirect")
            if away and not away.endswith(f":{PORT}"):
                return self._send(302, b"", extra={"Location": away + self.path})
            fs = self.files(m.group(2), urllib.parse.unquote(m.group(3)))
            return self.resolve(fs.get(urllib.parse.unquote(m.group(4))), method, self.commit_of(fs))
        m = re.match(r"^/api/(models|datasets|spaces)/([^/]+/[^/]+)/preupload/([^/]+)$", p)
        if m and method == "POST":
            files = json.loads(body)["files"]
            mode = lambda f: "regular" if MODE == "regular" or f["size"] < 1024 else "lfs"
            return self._send(200, {"files": [{"path": f["path"], "uploadMode": mode(f), "shouldIgnore": False} for f in files]})
        m = re.match(r"^/(datasets/|spaces/)?([^/]+/[^/]+)\.git/info/lfs/objects/batch$", p)
        if m and method == "POST":
            req = json.loads(body)
            t = "xet" if MODE == "xet" else "basic"
            return self._send(200, {"transfer": t, "objects": [{"oid": o["oid"], "size": o["size"]} for o in req["objects"]]}, "application/vnd.git-lfs+json")
        m = re.match(r"^/api/(models|datasets|spaces)/([^/]+/[^/]+)/xet-write-token/([^/]+)$", p)
        if m and method == "GET":
            return self._send(200, {"accessToken": "xet-tok", "exp": int(time.time()) + 3600, "casUrl": f"http://127.0.0.1:{PORT}"})
        if p.startswith("/v1/xorb-grants/"):
            return self._send(404, {"error": "no grants"})
        m = re.match(r"^/v1/xorbs/([^/]+)/([0-9a-f]{64})$", p)
        if m and method == "POST":
            if SLOW_XORB:
                time.sleep(SLOW_XORB)
            open(f"{STORE}/xorb_{m.group(2)}", "wb").write(body)
            return self._send(200, {"was_inserted": True})
        if p == "/v2/shards":
            return self._send(404, {"error": "v2 not here"})
        if p == "/v1/shards" and method == "POST":
            h = hashlib.sha256(body).hexdigest()
            open(f"{STORE}/shard_{h}", "wb").write(body)
            keep_shard_files(body)
            return self._send(200, {"result": 1})
        if p.startswith("/v1/chunks/"):
            return self._send(404, {"error": "not found"})
        if p == "/v1/telemetry":
            return self._send(200, {})
        m = re.match(r"^/api/(models|datasets|spaces)/([^/]+/[^/]+)/commit/([^/]+)$", p)
        if m and method == "POST":
            repo, rev = m.group(2), m.group(3)
            lines = [json.loads(l) for l in body.decode().splitlines() if l.strip()]
            summ = []
            with LOCK:
                fs = TREE["repos"].setdefault(repo, {"type": "dataset", "private": False, "revs": {}}).setdefault("revs", {}).setdefault(rev, {})
                for l in lines:
                    v = l["value"]
                    if l["key"] == "file":
                        raw = base64.b64decode(v["content"])
                        sha = keep_blob(raw)
                        fs[v["path"]] = {"size": len(raw), "sha256": sha, "oid": git_oid(raw), "lfs": False}
                        summ.append({"op": "file", "path": v["path"], "size": len(raw), "sha256": sha})
                    elif l["key"] == "lfsFile":
                        fs[v["path"]] = {"size": v["size"], "sha256": v["oid"], "oid": hashlib.sha1(v["oid"].encode()).hexdigest(), "lfs": True}
                        summ.append({"op": "lfsFile", "path": v["path"], "size": v["size"], "sha256": v["oid"]})
                    elif l["key"] == "deletedFile":
                        fs.pop(v["path"], None)
                        summ.append({"op": "delete", "path": v["path"]})
                    elif l["key"] == "header":
                        summ.append({"op": "header", "summary": v.get("summary")})
                TREE["commits"].append({"repo": repo, "rev": rev, "ops": summ})
                save()
            LOG.write("  COMMIT " + json.dumps(summ) + "\n")
            LOG.flush()
            oid = hashlib.sha1(json.dumps(summ).encode()).hexdigest()
            return self._send(200, {"commitUrl": f"http://127.0.0.1:{PORT}/datasets/{repo}/commit/{oid}", "commitOid": oid, "commitMessage": lines[0]["value"].get("summary", "")})
        return self._send(404, {"error": f"unhandled {method} {p}"})

    def do_GET(self):
        self.handle_any("GET")

    def do_POST(self):
        self.handle_any("POST")

    def do_PUT(self):
        self.handle_any("PUT")

    def do_HEAD(self):
        self.handle_any("HEAD")


if __name__ == "__main__":
    ThreadingHTTPServer(("127.0.0.1", PORT), H).serve_forever()
