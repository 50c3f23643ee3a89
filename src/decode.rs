//! decode: FFmpeg (through `ffmpeg-next`) from a video file to RGB frames at the annotation size.
//!
//! Contract: [`probe`] reads a container's video stream (size as displayed, frame rate, duration)
//! without decoding. Frames are handed out as displayed: a stream with rotation metadata (a display
//! matrix of a multiple of 90 degrees) is turned, and its annotation size is the displayed one; a
//! mirrored or odd-angle display is refused, naming the file.
//! [`Decoder`] decodes one video in a single forward pass per [`Segment`] (seeking to the keyframe before
//! a segment that starts ahead of the current position), scales each frame once with swscale to the
//! annotation size (down to `short_side`, aspect kept, never up) as packed RGB24, and hands every frame
//! to the caller in presentation order. [`sample`] turns that stream into exact picks: for each planned
//! timestamp, the decoded frame whose timestamp is nearest. Errors name the file; a corrupt packet is
//! skipped, a read error ends the pass with an error.

use ffmpeg::format::Pixel;
use ffmpeg::software::scaling::{context::Context as Scaler, flag::Flags};
use ffmpeg_next as ffmpeg;
use std::path::{Path, PathBuf};
use std::sync::Once;

/// The swscale filter used for every conversion (byte-identical to `ffmpeg -sws_flags bilinear`).
pub const SWS_FLAGS: Flags = Flags::BILINEAR;

#[derive(Debug, thiserror::Error)]
pub enum DecodeError {
    #[error("cannot open video {path} (is it a complete video file?)")]
    Open { path: PathBuf, source: ffmpeg::Error },
    #[error("video {path} cannot be found")]
    Missing { path: PathBuf, source: std::io::Error },
    #[error("video {path} has no video stream")]
    NoVideoStream { path: PathBuf },
    #[error("video {path}: {message}")]
    Invalid { path: PathBuf, message: String },
    #[error("cannot set up the decoder for {path}")]
    Codec { path: PathBuf, source: ffmpeg::Error },
    #[error("reading {path} failed at {at:.3} s (the file may be truncated or unreadable)")]
    Read { path: PathBuf, at: f64, source: ffmpeg::Error },
    #[error("cannot scale frames of {path}")]
    Scale { path: PathBuf, source: ffmpeg::Error },
}

/// What the container says about its video stream.
#[derive(Debug, Clone, PartialEq)]
pub struct VideoInfo {
    pub width: u32,
    pub height: u32,
    pub fps: f64,
    pub duration: f64,
    pub frames: Option<u64>,
    pub codec: String,
}

/// How a stream's frames are displayed: its display matrix (container rotation metadata), as the
/// number of quarter turns counter-clockwise from the coded frame (0..=3), as FFmpeg's own players
/// apply it. `Err` for a rotation that is not a multiple of 90 degrees, or a mirrored display.
fn quarter_turns(st: &ffmpeg::format::stream::Stream, path: &Path) -> Result<u8, DecodeError> {
    let Some(sd) = st.side_data().find(|sd| sd.kind() == ffmpeg::codec::packet::side_data::Type::DisplayMatrix) else {
        return Ok(0);
    };
    let d = sd.data();
    if d.len() < 36 {
        return Ok(0);
    }
    let m: Vec<i32> = d.chunks_exact(4).take(9).map(|c| i32::from_ne_bytes([c[0], c[1], c[2], c[3]])).collect();
    if (m[0] as i64 * m[4] as i64 - m[1] as i64 * m[3] as i64) < 0 {
        return Err(DecodeError::Invalid {
            path: path.into(),
            message: "its display matrix mirrors the picture, which egohafl does not apply: re-encode it as displayed (ffmpeg -i IN -c:v libx264 OUT)".into(),
        });
    }
    // SAFETY: `m` holds the 9 entries av_display_rotation_get reads.
    let deg = unsafe { ffmpeg::ffi::av_display_rotation_get(m.as_ptr()) };
    let q = (deg / 90.0).round();
    if !deg.is_finite() || (deg - q * 90.0).abs() > 1.0 {
        return Err(DecodeError::Invalid {
            path: path.into(),
            message: format!("it is displayed rotated by {deg:.1} degrees, not a multiple of 90: re-encode it as displayed (ffmpeg -i IN -c:v libx264 OUT)"),
        });
    }
    Ok((q as i64).rem_euclid(4) as u8)
}

/// `(w, h)` turned by `turns` quarter turns.
fn turned(w: u32, h: u32, turns: u8) -> (u32, u32) {
    if turns % 2 == 1 {
        (h, w)
    } else {
        (w, h)
    }
}

/// The annotation size for a source size: short side down to `short_side`, never up.
pub fn annotation_size(width: u32, height: u32, short_side: u32) -> (u32, u32) {
    let short = width.min(height);
    if short <= short_side {
        return (width, height);
    }
    let s = short_side as f64 / short as f64;
    let w = if width == short { short_side } else { (width as f64 * s).round() as u32 };
    let h = if height == short { short_side } else { (height as f64 * s).round() as u32 };
    (w.max(1), h.max(1))
}

/// Initialises FFmpeg once per process and silences its own logging (errors are reported by us).
pub fn init() {
    static ONCE: Once = Once::new();
    ONCE.call_once(|| {
        let _ = ffmpeg::init();
        ffmpeg::util::log::set_level(ffmpeg::util::log::Level::Fatal);
    });
}

fn open_input(path: &Path) -> Result<(ffmpeg::format::context::Input, usize), DecodeError> {
    init();
    match std::fs::metadata(path) {
        Err(e) => return Err(DecodeError::Missing { path: path.into(), source: e }),
        Ok(m) if m.len() == 0 => return Err(DecodeError::Invalid { path: path.into(), message: "the file is empty (0 bytes)".into() }),
        Ok(_) => {}
    }
    let ictx = ffmpeg::format::input(&path).map_err(|source| DecodeError::Open { path: path.into(), source })?;
    let idx = ictx
        .streams()
        .best(ffmpeg::media::Type::Video)
        .map(|s| s.index())
        .ok_or_else(|| DecodeError::NoVideoStream { path: path.into() })?;
    Ok((ictx, idx))
}

fn rate(r: ffmpeg::Rational) -> Option<f64> {
    (r.numerator() > 0 && r.denominator() > 0).then(|| r.numerator() as f64 / r.denominator() as f64)
}

pub fn probe(path: &Path) -> Result<VideoInfo, DecodeError> {
    let (ictx, idx) = open_input(path)?;
    let st = ictx.stream(idx).expect("stream index from best()");
    let par = st.parameters();
    let ctx = ffmpeg::codec::context::Context::from_parameters(par).map_err(|source| DecodeError::Codec { path: path.into(), source })?;
    let codec = ctx.id();
    let dec = ctx.decoder().video().map_err(|source| DecodeError::Codec { path: path.into(), source })?;
    let (width, height) = turned(dec.width(), dec.height(), quarter_turns(&st, path)?);
    if width == 0 || height == 0 {
        return Err(DecodeError::Invalid { path: path.into(), message: "the video stream has no frame size".into() });
    }
    let fps = rate(st.avg_frame_rate())
        .or_else(|| rate(st.rate()))
        .ok_or_else(|| DecodeError::Invalid { path: path.into(), message: "the video stream has no frame rate".into() })?;
    let tb = st.time_base();
    let stream_dur = (st.duration() > 0).then(|| st.duration() as f64 * tb.numerator() as f64 / tb.denominator() as f64);
    let fmt_dur = (ictx.duration() > 0).then(|| ictx.duration() as f64 / ffmpeg::ffi::AV_TIME_BASE as f64);
    let duration = stream_dur
        .or(fmt_dur)
        .ok_or_else(|| DecodeError::Invalid { path: path.into(), message: "the container has no duration".into() })?;
    Ok(VideoInfo {
        width,
        height,
        fps,
        duration,
        frames: (st.frames() > 0).then(|| st.frames() as u64),
        codec: format!("{codec:?}").to_lowercase(),
    })
}

/// One decoded frame at the annotation size, packed RGB24.
#[derive(Debug, Clone)]
pub struct Frame {
    /// Frame number at the stream's frame rate, from its timestamp.
    pub index: i64,
    /// Presentation time in seconds from the stream's start.
    pub time: f64,
    /// Shared, not copied: the sampler's one-frame look-ahead and the tracker's backward-tracking hold
    /// keep the decoded image itself (about 1.55 MB at 960x540 RGB24), so it is copied once, out of swscale.
    pub image: std::sync::Arc<image::RgbImage>,
}

/// What a run's decoding did, over every video it decoded: frames decoded (pre-roll included) and
/// packets the decoder refused and skipped. Reported in the summary and `last_run.json`, not in the
/// card: a rebuild served from the cache decodes nothing.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize)]
pub struct DecodeCounts {
    pub frames: u64,
    pub corrupt_packets: u64,
}

impl DecodeCounts {
    pub fn add(&mut self, other: DecodeCounts) {
        self.frames += other.frames;
        self.corrupt_packets += other.corrupt_packets;
    }
}

/// Decodes one video.
pub struct Decoder {
    path: PathBuf,
    ictx: ffmpeg::format::context::Input,
    stream: usize,
    decoder: ffmpeg::decoder::Video,
    scaler: Option<(Pixel, u32, u32, Scaler)>,
    time_base: f64,
    start_pts: i64,
    fps: f64,
    /// The annotation frame size, as displayed.
    out: (u32, u32),
    /// Quarter turns counter-clockwise from the coded frame to the displayed one.
    turns: u8,
    /// Time of the last frame handed out (for deciding whether a segment needs a seek).
    position: f64,
    pub corrupt_packets: u64,
    pub decoded_frames: u64,
    /// Frames before this time (the run-up from the keyframe before a seek target) are decoded but
    /// neither converted to RGB nor handed out.
    skip_before: f64,
    /// After a seek, before its first frame: `(target, how far before it the seek went)`.
    landing: Option<(f64, f64)>,
    /// A packet the demuxer marked corrupt (an MPEG-TS continuity error, a cut) was met: frames are not
    /// handed out until the next key frame, since those decoded meanwhile lack their references (FFmpeg
    /// conceals them: they are not the video's frames).
    damaged: bool,
    /// Frames decoded but not handed out as the video's: concealed (FFmpeg's corrupt flag or decode
    /// errors) or decoded after a corrupt packet before the next key frame.
    pub concealed_frames: u64,
}

/// How far before its target a seek may go looking for the keyframe the target needs (see
/// [`Decoder::seek`]): past it, frames missing before the target are a hole in the video.
pub const MAX_SEEK_BACK: f64 = 64.0;

/// What the frame callback wants next.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Flow {
    Continue,
    Stop,
}

impl Decoder {
    pub fn open(path: &Path, short_side: u32, threads: usize) -> Result<Self, DecodeError> {
        let (ictx, stream) = open_input(path)?;
        let st = ictx.stream(stream).expect("stream index from best()");
        let tb = st.time_base();
        let time_base = tb.numerator() as f64 / tb.denominator() as f64;
        let start_pts = if st.start_time() == ffmpeg::ffi::AV_NOPTS_VALUE { 0 } else { st.start_time() };
        let fps = rate(st.avg_frame_rate()).or_else(|| rate(st.rate())).unwrap_or(30.0);
        let mut ctx = ffmpeg::codec::context::Context::from_parameters(st.parameters())
            .map_err(|source| DecodeError::Codec { path: path.into(), source })?;
        if threads > 1 {
            ctx.set_threading(ffmpeg::codec::threading::Config {
                kind: ffmpeg::codec::threading::Type::Frame,
                count: threads,
                ..Default::default()
            });
        }
        let turns = quarter_turns(&st, path)?;
        let decoder = ctx.decoder().video().map_err(|source| DecodeError::Codec { path: path.into(), source })?;
        let (dw, dh) = turned(decoder.width(), decoder.height(), turns);
        let out = annotation_size(dw, dh, short_side);
        Ok(Self {
            path: path.into(),
            ictx,
            stream,
            decoder,
            scaler: None,
            time_base,
            start_pts,
            fps,
            out,
            turns,
            position: f64::NEG_INFINITY,
            corrupt_packets: 0,
            decoded_frames: 0,
            skip_before: f64::NEG_INFINITY,
            landing: None,
            damaged: false,
            concealed_frames: 0,
        })
    }

    pub fn fps(&self) -> f64 {
        self.fps
    }

    /// The annotation frame size `(width, height)`.
    pub fn out_size(&self) -> (u32, u32) {
        self.out
    }

    /// Seeks so that the next frames handed out start at or before `time` (the keyframe before it).
    /// A container without a keyframe index (MPEG-TS) may land on a frame that is no keyframe, and the
    /// decoder then gives nothing until the next one, after `time`: the first frame decoded after the
    /// seek is checked, and while it comes later than `time` the seek goes further back (1, 2, 4, ...
    /// up to [`MAX_SEEK_BACK`] s, or the file's start), so such a container is never taken for one with
    /// a hole in its timestamps. A real hole stays one.
    pub fn seek(&mut self, time: f64) -> Result<(), DecodeError> {
        self.seek_to(time, 0.0)
    }

    fn seek_to(&mut self, time: f64, back: f64) -> Result<(), DecodeError> {
        // The file's timeline starts at the stream's start time (1.4 s in an MPEG-TS, 0 in most MP4s):
        // frame times count from it, seek targets are on the file's own clock.
        let at = (time - back).max(0.0);
        let abs = at + self.start_pts as f64 * self.time_base;
        let ts = (abs * ffmpeg::ffi::AV_TIME_BASE as f64) as i64;
        // Back at the start: rewound by bytes where the demuxer can (an MPEG-TS seek to its first
        // timestamp can land past its first keyframe), else by time.
        // SAFETY: the context is open and owned by `self`; the call only moves its read position.
        let rewound = at <= 0.0
            && back > 0.0
            && unsafe { ffmpeg::ffi::avformat_seek_file(self.ictx.as_mut_ptr(), -1, i64::MIN, 0, 0, ffmpeg::ffi::AVSEEK_FLAG_BYTE) } >= 0;
        if !rewound {
            self.ictx.seek(ts, ..ts).map_err(|source| DecodeError::Read { path: self.path.clone(), at: time, source })?;
        }
        self.decoder.flush();
        self.damaged = false;
        self.position = f64::NEG_INFINITY;
        self.landing = Some((time, back));
        Ok(())
    }

    /// Decodes forward from the current position, handing each frame to `f` until it says stop or
    /// the stream ends.
    pub fn run(&mut self, f: &mut dyn FnMut(&Frame) -> Flow) -> Result<(), DecodeError> {
        let mut raw = ffmpeg::frame::Video::empty();
        loop {
            // A fresh packet per read: `av_read_frame` does not unreference the packet it is given, so
            // reusing one would leak every packet's data (about 1 MB per second of 1080p video).
            let mut packet = ffmpeg::Packet::empty();
            match packet.read(&mut self.ictx) {
                Ok(()) => {
                    if packet.stream() != self.stream {
                        continue;
                    }
                    if packet.is_corrupt() {
                        // Counted as skipped: the frames it and its dependants make are not handed out.
                        self.corrupt_packets += 1;
                        self.damaged = true;
                    }
                    match self.decoder.send_packet(&packet) {
                        Ok(()) => {}
                        Err(ffmpeg::Error::InvalidData) => {
                            self.corrupt_packets += 1;
                            continue;
                        }
                        Err(source) => return Err(DecodeError::Read { path: self.path.clone(), at: self.position.max(0.0), source }),
                    }
                }
                Err(ffmpeg::Error::Eof) => {
                    let _ = self.decoder.send_eof();
                    let _ = self.drain(&mut raw, f)?;
                    return Ok(());
                }
                Err(ffmpeg::Error::InvalidData) => {
                    self.corrupt_packets += 1;
                    continue;
                }
                Err(source) => return Err(DecodeError::Read { path: self.path.clone(), at: self.position.max(0.0), source }),
            }
            if self.drain(&mut raw, f)? == Flow::Stop {
                return Ok(());
            }
        }
    }

    fn drain(&mut self, raw: &mut ffmpeg::frame::Video, f: &mut dyn FnMut(&Frame) -> Flow) -> Result<Flow, DecodeError> {
        loop {
            match self.decoder.receive_frame(raw) {
                Ok(()) => {
                    self.decoded_frames += 1;
                    let pts = raw.timestamp().or(raw.pts()).unwrap_or(0);
                    let time = (pts - self.start_pts) as f64 * self.time_base;
                    // The first frame after a seek, later than the target: the seek landed past the
                    // keyframe before it; go further back (nothing of this run was handed out yet).
                    if let Some((target, back)) = self.landing.take() {
                        if time > target + 1.0 / self.fps && back < MAX_SEEK_BACK && target - back > 0.0 {
                            self.seek_to(target, if back == 0.0 { 1.0 } else { back * 2.0 })?;
                            return Ok(Flow::Continue);
                        }
                    }
                    if time < self.skip_before {
                        self.position = time;
                        continue;
                    }
                    if self.damaged && raw.is_key() && !raw.is_corrupt() && !raw.has_decode_errors() {
                        self.damaged = false;
                    }
                    if self.damaged || raw.is_corrupt() || raw.has_decode_errors() {
                        // Concealed, not the video's frame: a planned frame here is a hole (frames_missing).
                        self.concealed_frames += 1;
                        continue;
                    }
                    let frame = Frame { index: (time * self.fps).round() as i64, time, image: std::sync::Arc::new(self.to_rgb(raw)?) };
                    self.position = time;
                    if f(&frame) == Flow::Stop {
                        return Ok(Flow::Stop);
                    }
                }
                Err(ffmpeg::Error::Eof) => return Ok(Flow::Stop),
                Err(ffmpeg::Error::Other { errno }) if errno == ffmpeg::util::error::EAGAIN => return Ok(Flow::Continue),
                Err(ffmpeg::Error::InvalidData) => {
                    self.corrupt_packets += 1;
                    return Ok(Flow::Continue);
                }
                Err(source) => return Err(DecodeError::Read { path: self.path.clone(), at: self.position.max(0.0), source }),
            }
        }
    }

    fn to_rgb(&mut self, raw: &ffmpeg::frame::Video) -> Result<image::RgbImage, DecodeError> {
        let key = (raw.format(), raw.width(), raw.height());
        if self.scaler.as_ref().map(|s| (s.0, s.1, s.2)) != Some(key) {
            // Scaled in the coded orientation, then turned to the displayed one.
            let (w, h) = turned(self.out.0, self.out.1, self.turns);
            let s = Scaler::get(key.0, key.1, key.2, Pixel::RGB24, w, h, SWS_FLAGS)
                .map_err(|source| DecodeError::Scale { path: self.path.clone(), source })?;
            self.scaler = Some((key.0, key.1, key.2, s));
        }
        let scaler = &mut self.scaler.as_mut().expect("scaler set above").3;
        let mut rgb = ffmpeg::frame::Video::empty();
        scaler.run(raw, &mut rgb).map_err(|source| DecodeError::Scale { path: self.path.clone(), source })?;
        let (w, h) = (rgb.width() as usize, rgb.height() as usize);
        let stride = rgb.stride(0);
        let data = rgb.data(0);
        let mut buf = Vec::with_capacity(w * h * 3);
        for y in 0..h {
            buf.extend_from_slice(&data[y * stride..y * stride + w * 3]);
        }
        let coded = image::RgbImage::from_raw(w as u32, h as u32, buf).expect("buffer sized to the frame");
        Ok(match self.turns {
            1 => image::imageops::rotate270(&coded),
            2 => image::imageops::rotate180(&coded),
            3 => image::imageops::rotate90(&coded),
            _ => coded,
        })
    }

    /// Time of the last frame handed out.
    pub fn position(&self) -> f64 {
        self.position
    }
}

/// A stretch of the video decoded in one forward pass, with the timestamps to pick inside it.
#[derive(Debug, Clone)]
pub struct Segment {
    pub start: f64,
    /// Decoded through the first frame at or after `end` (`f64::INFINITY`: the stream's end), however
    /// early the targets are served.
    pub end: f64,
    /// `(time, id)`, sorted by time; `id` is the caller's.
    pub targets: Vec<(f64, usize)>,
}

/// What [`sample`] reports to its caller, in decode order.
pub enum Event<'a> {
    /// A new segment starts (trackers that restart per segment reset here).
    SegmentStart(usize),
    /// A decoded frame inside the current segment.
    Frame(&'a Frame),
    /// `frame` is the nearest decoded frame to the targets `ids`. Emitted after `Frame(frame)`, and
    /// possibly after the next frame's `Frame` too: a pick is only known once a later frame is seen.
    Pick { frame: &'a Frame, ids: &'a [usize] },
}

/// Decodes `segments` in order and picks, for every target, the decoded frame nearest in time, if one
/// lies within half a frame interval of it. Returns the ids of targets no frame could serve (the video
/// ends early, has a hole, or starts without a keyframe): those get no pick. `visit` answering
/// [`Flow::Stop`] to a frame ends its segment there once every target of it was seen (a tracker whose
/// post-roll can no longer change what it recorded); its answer to other events is not read.
pub fn sample(dec: &mut Decoder, segments: &[Segment], visit: &mut dyn FnMut(Event) -> Flow) -> Result<Vec<usize>, DecodeError> {
    let mut unresolved = Vec::new();
    let half_frame = 0.5 / dec.fps();
    // Half a frame, plus a millisecond for timestamps rounded to the stream's time base.
    let tolerance = half_frame + 1e-3;
    for (si, seg) in segments.iter().enumerate() {
        if seg.targets.is_empty() {
            continue;
        }
        if seg.start > 0.0
            && (dec.position() > seg.start - half_frame || seg.start - dec.position() > 1.0 || dec.position() == f64::NEG_INFINITY)
        {
            dec.seek(seg.start)?;
        }
        visit(Event::SegmentStart(si));
        // The run-up from the keyframe is decoded, not converted (it is never handed to `visit`).
        dec.skip_before = seg.start - half_frame * 2.0;
        let mut next = 0usize;
        let mut prev: Option<Frame> = None;
        let last_target = seg.targets.last().map(|t| t.0).unwrap_or(seg.end);
        let mut ids = Vec::new();
        dec.run(&mut |frame: &Frame| {
            if frame.time < seg.start - half_frame * 2.0 {
                return Flow::Continue; // before the segment (decoded from the keyframe after a seek)
            }
            let enough = visit(Event::Frame(frame)) == Flow::Stop;
            // Targets at or before this frame are served by this frame or the previous one, whichever is
            // nearer, and only within half a frame: a target in a hole (or before the first decodable
            // frame) has no frame, never a distant one.
            let mut picked_prev = Vec::new();
            ids.clear();
            while next < seg.targets.len() && seg.targets[next].0 <= frame.time {
                let (t, id) = seg.targets[next];
                match &prev {
                    Some(p) if t - p.time <= frame.time - t => {
                        if t - p.time <= tolerance {
                            picked_prev.push(id)
                        } else {
                            unresolved.push(id)
                        }
                    }
                    _ if frame.time - t <= tolerance => ids.push(id),
                    _ => unresolved.push(id),
                }
                next += 1;
            }
            if let (Some(p), false) = (&prev, picked_prev.is_empty()) {
                visit(Event::Pick { frame: p, ids: &picked_prev });
            }
            if !ids.is_empty() {
                visit(Event::Pick { frame, ids: &ids });
            }
            prev = Some(frame.clone());
            // Through the segment's end (so what is decoded never depends on the targets inside it), or
            // until the caller has seen enough, every target served.
            if (next >= seg.targets.len() && (frame.time >= seg.end || enough)) || frame.time > last_target.max(seg.end) + half_frame * 2.0
            {
                Flow::Stop
            } else {
                Flow::Continue
            }
        })?;
        // Stream ended: the last frame serves targets within half a frame after it.
        let mut tail = Vec::new();
        while next < seg.targets.len() {
            let (t, id) = seg.targets[next];
            match &prev {
                Some(p) if (t - p.time).abs() <= tolerance => tail.push(id),
                _ => unresolved.push(id),
            }
            next += 1;
        }
        if let (Some(p), false) = (&prev, tail.is_empty()) {
            visit(Event::Pick { frame: p, ids: &tail });
        }
    }
    dec.skip_before = f64::NEG_INFINITY;
    Ok(unresolved)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn annotation_size_scales_down_only() {
        assert_eq!(annotation_size(1920, 1440, 540), (720, 540));
        assert_eq!(annotation_size(1440, 1080, 540), (720, 540));
        assert_eq!(annotation_size(1080, 1920, 540), (540, 960));
        assert_eq!(annotation_size(640, 360, 540), (640, 360));
    }

    #[test]
    fn missing_and_empty_files_are_named() {
        let dir = tempfile::tempdir().unwrap();
        let e = probe(&dir.path().join("nope.mp4")).unwrap_err();
        assert!(e.to_string().contains("nope.mp4") && e.to_string().contains("cannot be found"), "{e}");
        assert!(!e.to_string().contains("complete video file"), "a missing file is not a broken one: {e}");
        let z = dir.path().join("zero.mp4");
        std::fs::write(&z, b"").unwrap();
        let e = probe(&z).unwrap_err();
        assert!(e.to_string().contains("empty"), "{e}");
        let t = dir.path().join("text.mp4");
        std::fs::write(&t, b"this is not a video at all, just some text").unwrap();
        assert!(matches!(probe(&t).unwrap_err(), DecodeError::Open { .. }));
    }
}
