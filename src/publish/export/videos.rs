//! `export --videos`: each source video re-encoded as SFHand's shipped config reads it: constant 30 fps
//! (`EgoHaFL_fps: 30`), 224-px short side, H.264 in MP4 (`v1/videos_224p/{video_id}.mp4`), decoded and
//! encoded with FFmpeg through ffmpeg-next.
//!
//! Contract: output frame `n` is the source frame nearest in time to `n / 30` s (the source's own clock,
//! the one the labels' timestamps use; a tie takes the earlier frame), so a frame SFHand reads at index
//! `k` shows time `k / 30` to within half a source frame. An odd side loses its last pixel row or
//! column (4:2:0 needs even sides; cropped, never resampled, so label pixels stay where they are). The
//! bytes are reproducible: the same source and settings give the same file (one encoder thread, a
//! colour conversion of zeroed frames). The file is written under a temporary name,
//! synced and renamed. Pure apart from reading the source and writing the one file.

use crate::decode::{DecodeError, Decoder, Flow};
use ffmpeg_next as ffmpeg;
use std::path::{Path, PathBuf};

/// SFHand's shipped `EgoHaFL_fps`.
pub const SFHAND_FPS: i32 = 30;
/// The short side of SFHand's `videos_224p`.
pub const SFHAND_SHORT_SIDE: u32 = 224;
/// Where an export keeps its videos, relative to the export folder.
pub const VIDEOS_DIR: &str = "v1/videos_224p";
/// x264's constant quality for the export (visually lossless at 224 px).
const CRF: &str = "18";
/// Bump when the export's video encoding changes in a way its settings string does not show: every
/// earlier export's videos are then encoded again.
const ENCODING_VERSION: u32 = 2;

fn encoder() -> Result<ffmpeg::Codec, VideoExportError> {
    ffmpeg::encoder::find_by_name("libx264").or_else(|| ffmpeg::encoder::find(ffmpeg::codec::Id::MPEG4)).ok_or(VideoExportError::NoEncoder)
}

/// The encoding settings recorded with each exported video: a later export re-encodes a video whose
/// settings differ.
pub fn settings() -> Result<String, VideoExportError> {
    Ok(format!(
        "egohafl video export v{ENCODING_VERSION}: {} preset veryfast crf {CRF} threads 1, {SFHAND_FPS} fps constant, {SFHAND_SHORT_SIDE}-px short side",
        encoder()?.name()
    ))
}

#[derive(Debug, thiserror::Error)]
pub enum VideoExportError {
    #[error(transparent)]
    Decode(#[from] DecodeError),
    #[error("cannot encode {path}")]
    Encode { path: PathBuf, source: ffmpeg::Error },
    #[error("cannot write {path}")]
    Io { path: PathBuf, source: std::io::Error },
    #[error(
        "{path} is not the video the dataset's labels were made on (tracked: {tracked}; now: {now}); build the dataset again from this video (its labels change with it), or put the tracked video back"
    )]
    NotTracked { path: PathBuf, tracked: String, now: String },
    #[error(
        "the dataset's sources.json records no identity for {path} (an earlier egohafl wrote it), so it cannot be checked to be the video the labels were made on: run the build (or `egohafl write`) again, which records it (from the cache: no model runs)"
    )]
    Unrecorded { path: PathBuf },
    #[error(
        "the dataset's sources.json records no whole-file hash for {path} (it was tracked by an earlier egohafl, or was unreadable then), so --verify cannot check it: run the build (or `egohafl write`) again, or export without --verify (the size and sampled ranges are still checked)"
    )]
    Unhashed { path: PathBuf },
    #[error("this FFmpeg has no H.264 or MPEG-4 encoder; install FFmpeg with libx264 (Debian's `libavcodec59` has it)")]
    NoEncoder,
}

/// What one video's export did.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct VideoExport {
    pub frames_in: u64,
    pub frames_out: u64,
    pub source_fps: f64,
}

struct Encoder {
    path: PathBuf,
    octx: ffmpeg::format::context::Output,
    enc: ffmpeg::encoder::Video,
    scaler: ffmpeg::software::scaling::Context,
    ost_tb: ffmpeg::Rational,
    size: (u32, u32),
    written: u64,
}

impl Encoder {
    fn new(path: &Path, size: (u32, u32)) -> Result<Self, VideoExportError> {
        let e = |source| VideoExportError::Encode { path: path.to_path_buf(), source };
        let mut octx = ffmpeg::format::output_as(&path, "mp4").map_err(e)?;
        let codec = encoder()?;
        let global = octx.format().flags().contains(ffmpeg::format::Flags::GLOBAL_HEADER);
        let mut ost = octx.add_stream(codec).map_err(e)?;
        let mut enc = ffmpeg::codec::context::Context::new_with_codec(codec).encoder().video().map_err(e)?;
        enc.set_width(size.0);
        enc.set_height(size.1);
        enc.set_format(ffmpeg::format::Pixel::YUV420P);
        enc.set_time_base((1, SFHAND_FPS));
        enc.set_frame_rate(Some((SFHAND_FPS, 1)));
        if global {
            enc.set_flags(ffmpeg::codec::Flags::GLOBAL_HEADER);
        }
        let mut opts = ffmpeg::Dictionary::new();
        opts.set("preset", "veryfast");
        opts.set("crf", CRF);
        // One thread: the same source gives the same bytes on every machine.
        opts.set("threads", "1");
        let enc = enc.open_as_with(codec, opts).map_err(e)?;
        ost.set_parameters(&enc);
        ost.set_time_base((1, SFHAND_FPS));
        octx.write_header().map_err(e)?;
        let ost_tb = octx.stream(0).expect("the stream added above").time_base();
        // A colour conversion only (an odd side is cropped by one pixel in `push`, never resampled).
        use ffmpeg::software::scaling::Flags;
        let scaler = ffmpeg::software::scaling::Context::get(
            ffmpeg::format::Pixel::RGB24,
            size.0,
            size.1,
            ffmpeg::format::Pixel::YUV420P,
            size.0,
            size.1,
            Flags::BILINEAR,
        )
        .map_err(e)?;
        Ok(Self { path: path.to_path_buf(), octx, enc, scaler, ost_tb, size, written: 0 })
    }

    /// Encodes one frame: `rgb` cropped to the even size (its last column or row dropped when odd).
    /// The frame's buffer is zeroed first: its row padding is otherwise uninitialised memory, which
    /// the conversion's SIMD reads, and the bytes written would differ from run to run.
    fn push(&mut self, rgb: &image::RgbImage) -> Result<(), VideoExportError> {
        let e = |source| VideoExportError::Encode { path: self.path.clone(), source };
        let (w, h) = self.size;
        let mut src = ffmpeg::frame::Video::new(ffmpeg::format::Pixel::RGB24, w, h);
        let stride = src.stride(0);
        src.data_mut(0).fill(0);
        let (row_bytes, n) = (rgb.width() as usize * 3, w.min(rgb.width()) as usize * 3);
        for (y, row) in rgb.as_raw().chunks_exact(row_bytes.max(1)).take(h as usize).enumerate() {
            src.data_mut(0)[y * stride..y * stride + n].copy_from_slice(&row[..n]);
        }
        let mut yuv = ffmpeg::frame::Video::new(ffmpeg::format::Pixel::YUV420P, self.size.0, self.size.1);
        for plane in 0..3 {
            yuv.data_mut(plane).fill(0);
        }
        self.scaler.run(&src, &mut yuv).map_err(e)?;
        yuv.set_pts(Some(self.written as i64));
        self.enc.send_frame(&yuv).map_err(e)?;
        self.written += 1;
        self.drain()
    }

    fn drain(&mut self) -> Result<(), VideoExportError> {
        let mut pkt = ffmpeg::Packet::empty();
        while self.enc.receive_packet(&mut pkt).is_ok() {
            pkt.set_stream(0);
            pkt.rescale_ts((1, SFHAND_FPS), self.ost_tb);
            pkt.write_interleaved(&mut self.octx).map_err(|source| VideoExportError::Encode { path: self.path.clone(), source })?;
        }
        Ok(())
    }

    fn finish(mut self) -> Result<u64, VideoExportError> {
        self.enc.send_eof().map_err(|source| VideoExportError::Encode { path: self.path.clone(), source })?;
        self.drain()?;
        self.octx.write_trailer().map_err(|source| VideoExportError::Encode { path: self.path.clone(), source })?;
        Ok(self.written)
    }
}

/// Re-encodes `src` into `dest` at 30 fps and a 224-px short side (even sides, for 4:2:0); `tick` is
/// called once per frame written (for a progress bar).
pub fn export_video(src: &Path, dest: &Path, tick: &dyn Fn()) -> Result<VideoExport, VideoExportError> {
    // One decoder thread: with frame threading, which pooled buffer a frame lands in depends on the
    // threads' timing, and swscale's SIMD reads a few bytes of its padding, so a loaded machine gave
    // other bytes (measured: carphone's export, 3 sizes in 5 runs of the suite). Videos are exported
    // side by side, so the cores stay busy.
    let mut dec = Decoder::open(src, SFHAND_SHORT_SIDE, 1)?;
    let from = dec.out_size();
    let size = ((from.0 & !1).max(2), (from.1 & !1).max(2));
    let tmp = crate::util::atomic::temp_path(dest);
    let mut enc = Encoder::new(&tmp, size)?;
    let step = 1.0 / SFHAND_FPS as f64;
    let (source_fps, mut frames_in) = (dec.fps(), 0u64);
    // The last frame handed out, kept until the next one shows which is nearer each output time.
    let mut prev: Option<(f64, std::sync::Arc<image::RgbImage>)> = None;
    let mut failed = None;
    dec.run(&mut |f| {
        frames_in += 1;
        let result = (|| {
            while let Some((tp, img)) = &prev {
                let target = enc.written as f64 * step;
                if target >= f.time {
                    break;
                }
                // `target` lies before this frame: the nearer of the two (the earlier on a tie).
                let pick = if target - tp <= f.time - target { img } else { &f.image };
                enc.push(pick)?;
                tick();
            }
            if prev.is_none() {
                // Output times before the first frame show the first frame.
                while (enc.written as f64 * step) < f.time {
                    enc.push(&f.image)?;
                    tick();
                }
            }
            Ok::<(), VideoExportError>(())
        })();
        if let Err(e) = result {
            failed = Some(e);
            return Flow::Stop;
        }
        prev = Some((f.time, std::sync::Arc::clone(&f.image)));
        Flow::Continue
    })?;
    if let Some(e) = failed {
        let _ = std::fs::remove_file(&tmp);
        return Err(e);
    }
    // The last frame shows until the source's end (one source frame after its start).
    if let Some((tp, img)) = &prev {
        let end = tp + 1.0 / source_fps.max(1.0);
        while (enc.written as f64 * step) < end - step / 2.0 {
            enc.push(img)?;
            tick();
        }
    }
    let frames_out = enc.finish()?;
    crate::util::atomic::sync_and_rename(&tmp, dest).map_err(|source| VideoExportError::Io { path: dest.to_path_buf(), source })?;
    Ok(VideoExport { frames_in, frames_out, source_fps })
}
