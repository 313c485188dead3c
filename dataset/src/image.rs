//! Image decoding (PNG, JPEG) and the PNG encoders used by a recorder.

use crate::error::{file_err, DatasetError};
use std::path::Path;
use zune_jpeg::zune_core::bytestream::ZCursor;
use zune_jpeg::zune_core::colorspace::ColorSpace;
use zune_jpeg::zune_core::options::DecoderOptions;
use zune_jpeg::JpegDecoder;

/// Largest image side accepted, in pixels (larger headers are refused before anything is
/// allocated).
pub const MAX_SIDE: u32 = 16384;

const PNG_MAGIC: [u8; 8] = [0x89, b'P', b'N', b'G', 0x0d, 0x0a, 0x1a, 0x0a];
const JPEG_MAGIC: [u8; 3] = [0xff, 0xd8, 0xff];

/// An RGB8 image: `rgb` is `[H, W, 3]` row-major, interleaved R, G, B, 8 bits each (sRGB as stored,
/// no colour management).
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Image {
    /// Columns, in pixels.
    pub width: u32,
    /// Rows, in pixels.
    pub height: u32,
    /// `3 * width * height` bytes, row-major, R G B per pixel.
    pub rgb: Vec<u8>,
}

enum Kind {
    Png,
    Jpeg,
}

fn kind(path: &Path, bytes: &[u8]) -> Result<Kind, DatasetError> {
    if bytes.starts_with(&PNG_MAGIC) {
        Ok(Kind::Png)
    } else if bytes.starts_with(&JPEG_MAGIC) {
        Ok(Kind::Jpeg)
    } else if bytes.is_empty() {
        Err(file_err(
            path,
            "is empty; it should be a PNG or JPEG image (re-copy or re-record it)",
        ))
    } else {
        let head: Vec<String> = bytes.iter().take(8).map(|b| format!("{b:02x}")).collect();
        Err(file_err(
            path,
            format!(
                "is neither a PNG nor a JPEG image (it starts with bytes {}); only PNG and JPEG \
                 files are read, recognised by their first bytes, not by their names",
                head.join(" ")
            ),
        ))
    }
}

fn check_dims(
    path: &Path,
    what: &str,
    w: u32,
    h: u32,
    expect: Option<(u32, u32)>,
) -> Result<(), DatasetError> {
    if w == 0 || h == 0 || w > MAX_SIDE || h > MAX_SIDE {
        return Err(file_err(
            path,
            format!(
                "{what} says it is {w}x{h} pixels; each side must be 1 to {MAX_SIDE} (the file is \
                 corrupt or not a camera frame)"
            ),
        ));
    }
    if let Some((ew, eh)) = expect {
        if (w, h) != (ew, eh) {
            return Err(file_err(
                path,
                format!(
                    "is {w}x{h} pixels (width x height), but the sequence's images are {ew}x{eh}; \
                     every frame of a sequence must have the size its intrinsics are for"
                ),
            ));
        }
    }
    Ok(())
}

fn png_msg(e: png::DecodingError) -> String {
    match e {
        png::DecodingError::IoError(e) if e.kind() == std::io::ErrorKind::UnexpectedEof => {
            "is a truncated PNG (its data ends early); re-copy or re-record the file".to_string()
        }
        e => format!("is not a readable PNG ({e}); re-copy or re-record the file"),
    }
}

/// Size of an image (width, height in pixels) from its header alone.
pub(crate) fn image_size(path: &Path, bytes: &[u8]) -> Result<(u32, u32), DatasetError> {
    match kind(path, bytes)? {
        Kind::Png => {
            let dec = png::Decoder::new(bytes);
            let reader = dec.read_info().map_err(|e| file_err(path, png_msg(e)))?;
            let info = reader.info();
            check_dims(path, "its PNG header", info.width, info.height, None)?;
            Ok((info.width, info.height))
        }
        Kind::Jpeg => {
            let mut dec = JpegDecoder::new_with_options(ZCursor::new(bytes), jpeg_options());
            dec.decode_headers().map_err(|e| jpeg_err(path, e))?;
            let info = dec
                .info()
                .ok_or_else(|| file_err(path, "is a JPEG without a frame header"))?;
            let (w, h) = (u32::from(info.width), u32::from(info.height));
            check_dims(path, "its JPEG header", w, h, None)?;
            Ok((w, h))
        }
    }
}

fn jpeg_options() -> DecoderOptions {
    DecoderOptions::default()
        .jpeg_set_out_colorspace(ColorSpace::RGB)
        .set_strict_mode(true)
        .set_max_width(MAX_SIDE as usize)
        .set_max_height(MAX_SIDE as usize)
}

fn jpeg_err(path: &Path, e: zune_jpeg::errors::DecodeErrors) -> DatasetError {
    file_err(
        path,
        format!("is not a readable JPEG ({e}); re-copy or re-record the file"),
    )
}

/// Decodes a PNG or JPEG image (told apart by their first bytes, not by the file name) to RGB8.
///
/// PNG: 8-bit RGB, RGBA, grey and grey+alpha (and palette and low-bit grey, expanded); 16-bit
/// samples are reduced to their high byte; alpha is dropped (not composited); grey is copied to
/// R, G and B. JPEG: baseline and progressive, colour or grey, converted to RGB. A truncated or
/// corrupt file is an error naming `path` (used only for messages).
pub fn decode_image(path: &Path, bytes: &[u8]) -> Result<Image, DatasetError> {
    decode_image_sized(path, bytes, None)
}

/// [`decode_image`] that refuses, before decoding the pixels, an image whose size is not `expect`
/// (width, height).
pub(crate) fn decode_image_sized(
    path: &Path,
    bytes: &[u8],
    expect: Option<(u32, u32)>,
) -> Result<Image, DatasetError> {
    match kind(path, bytes)? {
        Kind::Png => decode_png_rgb(path, bytes, expect),
        Kind::Jpeg => decode_jpeg_rgb(path, bytes, expect),
    }
}

fn decode_png_rgb(
    path: &Path,
    bytes: &[u8],
    expect: Option<(u32, u32)>,
) -> Result<Image, DatasetError> {
    let mut dec = png::Decoder::new(bytes);
    dec.set_transformations(png::Transformations::EXPAND | png::Transformations::STRIP_16);
    let mut reader = dec.read_info().map_err(|e| file_err(path, png_msg(e)))?;
    let (w, h) = (reader.info().width, reader.info().height);
    check_dims(path, "its PNG header", w, h, expect)?;
    let mut buf = vec![0u8; reader.output_buffer_size()];
    let out = reader
        .next_frame(&mut buf)
        .map_err(|e| file_err(path, png_msg(e)))?;
    // Read on to the end-of-image chunk, so that a file cut short after its pixel data is refused.
    reader.finish().map_err(|e| file_err(path, png_msg(e)))?;
    let channels = match out.color_type {
        png::ColorType::Grayscale => 1,
        png::ColorType::GrayscaleAlpha => 2,
        png::ColorType::Rgb => 3,
        png::ColorType::Rgba => 4,
        png::ColorType::Indexed => {
            return Err(file_err(
                path,
                "is a palette PNG that could not be expanded; save it as RGB",
            ))
        }
    };
    if out.bit_depth != png::BitDepth::Eight {
        return Err(file_err(
            path,
            format!(
                "is a PNG with {:?}-bit samples that could not be reduced to 8 bits; save it as 8-bit RGB",
                out.bit_depth
            ),
        ));
    }
    let pixels = w as usize * h as usize;
    let line = out.line_size;
    if line < w as usize * channels || buf.len() < line * h as usize {
        return Err(file_err(
            path,
            "is a PNG whose decoded size does not match its header",
        ));
    }
    let mut rgb = Vec::with_capacity(3 * pixels);
    for row in buf.chunks_exact(line).take(h as usize) {
        for px in row[..w as usize * channels].chunks_exact(channels) {
            match channels {
                1 | 2 => rgb.extend_from_slice(&[px[0], px[0], px[0]]),
                _ => rgb.extend_from_slice(&px[..3]),
            }
        }
    }
    Ok(Image {
        width: w,
        height: h,
        rgb,
    })
}

fn decode_jpeg_rgb(
    path: &Path,
    bytes: &[u8],
    expect: Option<(u32, u32)>,
) -> Result<Image, DatasetError> {
    // A JPEG ends with an end-of-image marker (FF D9) after its last start-of-scan (FF DA);
    // entropy-coded data never holds either, so a file without one after the other was cut short
    // (the decoder alone may fill the missing rows with grey).
    let last = |m: [u8; 2]| bytes.windows(2).rposition(|w| w == m);
    let complete = match (last([0xff, 0xda]), last([0xff, 0xd9])) {
        (Some(sos), Some(eoi)) => eoi > sos,
        (None, Some(_)) => true,
        (_, None) => false,
    };
    if !complete {
        return Err(file_err(
            path,
            "is a truncated JPEG (it has no end-of-image marker); re-copy or re-record the file",
        ));
    }
    let mut dec = JpegDecoder::new_with_options(ZCursor::new(bytes), jpeg_options());
    dec.decode_headers().map_err(|e| jpeg_err(path, e))?;
    let info = dec
        .info()
        .ok_or_else(|| file_err(path, "is a JPEG without a frame header"))?;
    let (w, h) = (u32::from(info.width), u32::from(info.height));
    check_dims(path, "its JPEG header", w, h, expect)?;
    let n = dec
        .output_buffer_size()
        .ok_or_else(|| file_err(path, "is a JPEG whose size overflows"))?;
    let components = dec.output_colorspace().map(|c| c.num_components());
    let pixels = w as usize * h as usize;
    let mut buf = vec![0u8; n];
    dec.decode_into(&mut buf).map_err(|e| jpeg_err(path, e))?;
    let rgb =
        match components {
            Some(3) if buf.len() == 3 * pixels => buf,
            Some(1) if buf.len() == pixels => buf.iter().flat_map(|&g| [g, g, g]).collect(),
            Some(4) if buf.len() == 4 * pixels => buf
                .chunks_exact(4)
                .flat_map(|p| [p[0], p[1], p[2]])
                .collect(),
            _ => return Err(file_err(
                path,
                "is a JPEG that did not decode to RGB; save it as an RGB or grey JPEG or as PNG",
            )),
        };
    Ok(Image {
        width: w,
        height: h,
        rgb,
    })
}

/// Decodes a 16-bit grey depth PNG to its raw values (row-major), refusing any other format and,
/// before decoding the pixels, a size other than `expect` (width, height).
pub(crate) fn decode_depth_raw(
    path: &Path,
    bytes: &[u8],
    expect: (u32, u32),
) -> Result<Vec<u16>, DatasetError> {
    if !bytes.starts_with(&PNG_MAGIC) {
        return Err(file_err(
            path,
            "is not a PNG; depth maps must be 16-bit grey PNGs",
        ));
    }
    let mut dec = png::Decoder::new(bytes);
    dec.set_transformations(png::Transformations::IDENTITY);
    let mut reader = dec.read_info().map_err(|e| file_err(path, png_msg(e)))?;
    let info = reader.info();
    let (w, h, ct, bd) = (info.width, info.height, info.color_type, info.bit_depth);
    if ct != png::ColorType::Grayscale || bd != png::BitDepth::Sixteen {
        return Err(file_err(
            path,
            format!(
                "is a {}-bit {} PNG, but depth maps must be 16-bit grey (one channel); write depth \
                 as 16-bit grey PNG",
                bd as u8,
                color_name(ct)
            ),
        ));
    }
    check_dims(path, "its PNG header", w, h, Some(expect))?;
    let mut buf = vec![0u8; reader.output_buffer_size()];
    reader
        .next_frame(&mut buf)
        .map_err(|e| file_err(path, png_msg(e)))?;
    reader.finish().map_err(|e| file_err(path, png_msg(e)))?;
    let pixels = w as usize * h as usize;
    if buf.len() < 2 * pixels {
        return Err(file_err(
            path,
            "is a PNG whose decoded size does not match its header",
        ));
    }
    Ok(buf[..2 * pixels]
        .chunks_exact(2)
        .map(|c| u16::from_be_bytes([c[0], c[1]]))
        .collect())
}

fn color_name(ct: png::ColorType) -> &'static str {
    match ct {
        png::ColorType::Grayscale => "grey",
        png::ColorType::GrayscaleAlpha => "grey+alpha",
        png::ColorType::Rgb => "RGB",
        png::ColorType::Rgba => "RGBA",
        png::ColorType::Indexed => "palette",
    }
}

fn check_buffer(
    what: &'static str,
    width: u32,
    height: u32,
    per_pixel: usize,
    got: usize,
) -> Result<(), DatasetError> {
    if width == 0 || height == 0 || width > MAX_SIDE || height > MAX_SIDE {
        return Err(DatasetError::Encode {
            what,
            msg: format!("the size {width}x{height} is out of range; each side must be 1 to {MAX_SIDE} pixels"),
        });
    }
    let expected = width as usize * height as usize * per_pixel;
    if got != expected {
        return Err(DatasetError::Encode {
            what,
            msg: format!(
                "{got} values were given, but a {width}x{height} image needs {expected}; pass a \
                 row-major buffer of the image's size"
            ),
        });
    }
    Ok(())
}

fn encode_png(
    what: &'static str,
    width: u32,
    height: u32,
    color: png::ColorType,
    depth: png::BitDepth,
    data: &[u8],
) -> Result<Vec<u8>, DatasetError> {
    let err = |e: png::EncodingError| DatasetError::Encode {
        what,
        msg: e.to_string(),
    };
    let mut out = Vec::with_capacity(data.len() / 2 + 1024);
    {
        let mut enc = png::Encoder::new(&mut out, width, height);
        enc.set_color(color);
        enc.set_depth(depth);
        enc.set_compression(png::Compression::Fast);
        let mut w = enc.write_header().map_err(err)?;
        w.write_image_data(data).map_err(err)?;
        w.finish().map_err(err)?;
    }
    Ok(out)
}

/// Encodes an RGB8 image (`rgb` is `[H, W, 3]` row-major, `3 * width * height` bytes) as an 8-bit
/// RGB PNG, lossless.
pub fn encode_rgb_png(width: u32, height: u32, rgb: &[u8]) -> Result<Vec<u8>, DatasetError> {
    check_buffer("rgb PNG", width, height, 3, rgb.len())?;
    encode_png(
        "rgb PNG",
        width,
        height,
        png::ColorType::Rgb,
        png::BitDepth::Eight,
        rgb,
    )
}

/// Converts depth in mm to 16-bit depth PNG units: `round(d * units_per_mm)`; 0 for invalid,
/// non-finite or non-positive depth; a valid depth is at least 1 and saturates at 65535.
pub(crate) fn quantise_depth(d: f32, units_per_mm: f64) -> u16 {
    if d.is_finite() && d > 0.0 {
        (d as f64 * units_per_mm).round().clamp(1.0, 65535.0) as u16
    } else {
        0
    }
}

/// Encodes a depth map in millimetres (`[H, W]` row-major, z in the camera frame) as a 16-bit grey
/// PNG with `units_per_mm` units per millimetre (for example 100 as dsn-sim writes, 5 for TUM's
/// 5000 per metre): the value is `round(depth_mm * units_per_mm)`, 0 for invalid, non-finite or
/// non-positive depth; a valid depth stays at least 1 and saturates at 65535.
pub fn encode_depth_png(
    width: u32,
    height: u32,
    depth_mm: &[f32],
    units_per_mm: f64,
) -> Result<Vec<u8>, DatasetError> {
    check_buffer("depth PNG", width, height, 1, depth_mm.len())?;
    if !(units_per_mm.is_finite() && units_per_mm > 0.0) {
        return Err(DatasetError::Encode {
            what: "depth PNG",
            msg: format!("units_per_mm must be positive and finite, got {units_per_mm}"),
        });
    }
    let mut be = Vec::with_capacity(2 * depth_mm.len());
    for &d in depth_mm {
        be.extend_from_slice(&quantise_depth(d, units_per_mm).to_be_bytes());
    }
    encode_png(
        "depth PNG",
        width,
        height,
        png::ColorType::Grayscale,
        png::BitDepth::Sixteen,
        &be,
    )
}
