//! A video file read through libav (FFmpeg's libraries, the ffmpeg-next
//! crate) with the scaling before the colour conversion: the decoder's
//! 4:2:0 planes are resized to the working size one by one (8-bit
//! single-channel resizes, OpenCV's fastest) and only the working pixels
//! are converted to BGR, where OpenCV's reader converts every frame to
//! full-size BGR first and the resize then reads all of it again. (libav's
//! own scaler, `sws_scale`, would do both in one call, but its context is
//! not `Send` in ffmpeg-next and the capture thread is not the one that
//! opens the file.) One decoding thread: a webcam replacement shares the
//! machine with a game and a streaming app, and a second thread costs CPU
//! (synchronisation) without saving any.

use std::path::Path;

use ffmpeg::format::Pixel;
use ffmpeg::util::frame::Video as VideoFrame;
use ffmpeg_next as ffmpeg;
use opencv::core::{Mat, Size, Vec3b};
use opencv::imgproc;

use super::scale::shrink_interpolation;
use crate::image::ImageBgr8;

/// Decoding threads: see the module documentation.
const DECODE_THREADS: usize = 1;

/// A video's frames, decoded and converted to BGR at `work_size`.
pub struct LibavReader {
    input: ffmpeg::format::context::Input,
    stream_index: usize,
    decoder: ffmpeg::decoder::Video,
    input_size: (u32, u32),
    work_size: (u32, u32),
    decoded: VideoFrame,
    /// The working-size I420 image (Y rows, then U, then V), reused.
    planes: Vec<u8>,
    /// End of file reached and the decoder told so: only its buffered
    /// frames are left.
    draining: bool,
}

impl std::fmt::Debug for LibavReader {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("LibavReader")
            .field("input_size", &self.input_size)
            .field("work_size", &self.work_size)
            .finish()
    }
}

impl LibavReader {
    /// Opens `path`'s best video stream; frames come at `work_size`, or the
    /// input's own size when `None`. The error says what libav refused.
    pub fn open(path: &Path, work_size: Option<(u32, u32)>) -> Result<LibavReader, String> {
        ffmpeg::init().map_err(|e| format!("libav: {e}"))?;
        ffmpeg::util::log::set_level(ffmpeg::util::log::Level::Error);
        let input = ffmpeg::format::input(path).map_err(|e| format!("libav open: {e}"))?;
        let stream = input
            .streams()
            .best(ffmpeg::media::Type::Video)
            .ok_or_else(|| "no video stream".to_string())?;
        let stream_index = stream.index();
        let mut context = ffmpeg::codec::context::Context::from_parameters(stream.parameters())
            .map_err(|e| format!("libav codec parameters: {e}"))?;
        context.set_threading(ffmpeg::codec::threading::Config {
            kind: ffmpeg::codec::threading::Type::Frame,
            count: DECODE_THREADS,
            ..Default::default()
        });
        let decoder = context
            .decoder()
            .video()
            .map_err(|e| format!("libav decoder: {e}"))?;
        let input_size = (decoder.width(), decoder.height());
        if decoder.format() != Pixel::YUV420P {
            return Err(format!(
                "pixel format {:?} (only 4:2:0 YUV is scaled here)",
                decoder.format()
            ));
        }
        let work_size = work_size.unwrap_or(input_size);
        let even = |(w, h): (u32, u32)| w % 2 == 0 && h % 2 == 0;
        if !even(input_size) || !even(work_size) {
            return Err(format!(
                "odd size {}x{} or {}x{} (4:2:0 planes need even sides)",
                input_size.0, input_size.1, work_size.0, work_size.1
            ));
        }
        Ok(LibavReader {
            input,
            stream_index,
            decoder,
            input_size,
            work_size,
            decoded: VideoFrame::empty(),
            planes: vec![0; work_size.0 as usize * work_size.1 as usize * 3 / 2],
            draining: false,
        })
    }

    /// The next frame; `None` at the end of the stream.
    pub fn next_frame(&mut self) -> Result<Option<ImageBgr8>, String> {
        loop {
            match self.decoder.receive_frame(&mut self.decoded) {
                Ok(()) => return self.convert().map(Some),
                Err(ffmpeg::Error::Eof) => return Ok(None),
                Err(ffmpeg::Error::Other { errno }) if errno == ffmpeg::util::error::EAGAIN => {}
                Err(e) => return Err(format!("libav decode: {e}")),
            }
            if self.draining {
                return Ok(None);
            }
            let mut packet = ffmpeg::Packet::empty();
            match packet.read(&mut self.input) {
                Ok(()) => {
                    if packet.stream() == self.stream_index {
                        self.decoder
                            .send_packet(&packet)
                            .map_err(|e| format!("libav decode: {e}"))?;
                    }
                }
                Err(ffmpeg::Error::Eof) => {
                    self.draining = true;
                    self.decoder
                        .send_eof()
                        .map_err(|e| format!("libav decode: {e}"))?;
                }
                Err(e) => return Err(format!("libav read: {e}")),
            }
        }
    }

    fn convert(&mut self) -> Result<ImageBgr8, String> {
        let size = (self.decoded.width(), self.decoded.height());
        if size != self.input_size {
            return Err(format!(
                "a frame is {}x{}, the stream's first was {}x{}",
                size.0, size.1, self.input_size.0, self.input_size.1
            ));
        }
        let (width, height) = self.work_size;
        let (w, h) = (width as usize, height as usize);
        let luma_bytes = w * h;
        let chroma_bytes = luma_bytes / 4;
        let (luma, chroma) = self.planes.split_at_mut(luma_bytes);
        let (u, v) = chroma.split_at_mut(chroma_bytes);
        let (in_w, in_h) = self.input_size;
        for (plane, out, (pw, ph), (ow, oh)) in [
            (0, luma, (in_w, in_h), (width, height)),
            (1, u, (in_w / 2, in_h / 2), (width / 2, height / 2)),
            (2, v, (in_w / 2, in_h / 2), (width / 2, height / 2)),
        ] {
            resize_plane(
                self.decoded.data(plane),
                self.decoded.stride(plane),
                (pw, ph),
                out,
                (ow, oh),
            )?;
        }
        let i420 = Mat::new_rows_cols_with_bytes::<u8>((h * 3 / 2) as i32, w as i32, &self.planes)
            .map_err(|e| format!("wrap I420 image: {e}"))?;
        let mut out = ImageBgr8::new(width, height);
        {
            let mut dst =
                Mat::new_rows_cols_with_bytes_mut::<Vec3b>(h as i32, w as i32, &mut out.data)
                    .map_err(|e| format!("wrap BGR image: {e}"))?;
            imgproc::cvt_color(&i420, &mut dst, imgproc::COLOR_YUV2BGR_I420, 0)
                .map_err(|e| format!("I420 to BGR: {e}"))?;
        }
        Ok(out)
    }
}

/// One 8-bit plane of `size` with rows `stride` bytes apart, resized
/// into the packed `out` of `out_size`.
fn resize_plane(
    data: &[u8],
    stride: usize,
    (width, height): (u32, u32),
    out: &mut [u8],
    (out_w, out_h): (u32, u32),
) -> Result<(), String> {
    // A view with the decoder's row stride: no copy of the full plane.
    let full = data
        .get(..stride * height as usize)
        .ok_or_else(|| "a plane shorter than its rows".to_string())?;
    let strided = Mat::new_rows_cols_with_bytes::<u8>(height as i32, stride as i32, full)
        .map_err(|e| format!("wrap plane: {e}"))?;
    let src = Mat::roi(
        &strided,
        opencv::core::Rect::new(0, 0, width as i32, height as i32),
    )
    .map_err(|e| format!("wrap plane: {e}"))?;
    let mut dst = Mat::new_rows_cols_with_bytes_mut::<u8>(out_h as i32, out_w as i32, out)
        .map_err(|e| format!("wrap plane: {e}"))?;
    imgproc::resize(
        &src,
        &mut dst,
        Size::new(out_w as i32, out_h as i32),
        0.0,
        0.0,
        shrink_interpolation((width, height), (out_w, out_h)),
    )
    .map_err(|e| format!("resize plane to {out_w}x{out_h}: {e}"))
}
