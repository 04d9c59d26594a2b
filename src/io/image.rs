//! Image files: PNG (tone-mapped 8-bit sRGB), OpenEXR and PFM (linear RGB f32 radiance,
//! W/(m^2 sr)).
//!
//! * PNG: [`crate::render::tonemap`] with the given exposure (a linear factor on radiance;
//!   `None` = automatic), RGB 8-bit, row 0 at the top.
//! * EXR: channels `R`, `G`, `B` as 32-bit float, ZIP-compressed scanlines (readable by every
//!   EXR reader, including the project's reference scripts), row 0 at the top.
//! * PFM: `PF\n<w> <h>\n-1\n` then little-endian f32 RGB, **bottom row first** as the format
//!   prescribes (a negative scale means little endian; its magnitude is ignored on reading).
//!
//! Every file is written through [`crate::io::write_atomically`]: a temporary file beside the
//! target, flushed to disk and renamed over the target only when complete, so a failure never
//! leaves a partial or truncated output.

use crate::render::camera::MAX_DIMENSION;
use crate::render::{tonemap, Image, RenderError};
use std::fs::{self, File};
use std::io::{self, BufWriter, Write};
use std::path::{Path, PathBuf};

/// Why an image could not be written or read. Every variant names the file.
#[derive(Debug, thiserror::Error)]
pub enum ImageError {
    /// Creating, writing or renaming the file failed.
    #[error("cannot write {}: {source}", path.display())]
    Write {
        /// The output file.
        path: PathBuf,
        /// The underlying error.
        #[source]
        source: io::Error,
    },
    /// Opening or reading the file failed.
    #[error("cannot read {}: {source}", path.display())]
    Read {
        /// The input file.
        path: PathBuf,
        /// The underlying error.
        #[source]
        source: io::Error,
    },
    /// The extension is not one of .png, .exr, .pfm.
    #[error("{}: unsupported image format {extension:?}: use .png, .exr or .pfm", path.display())]
    UnsupportedFormat {
        /// The file.
        path: PathBuf,
        /// Its extension (empty if none).
        extension: String,
    },
    /// The EXR library failed (encoding, decoding or a malformed file).
    #[error("{}: OpenEXR: {source}", path.display())]
    Exr {
        /// The file.
        path: PathBuf,
        /// The underlying error.
        #[source]
        source: exr::error::Error,
    },
    /// PNG encoding failed.
    #[error("{}: PNG: {source}", path.display())]
    Png {
        /// The file.
        path: PathBuf,
        /// The underlying error.
        #[source]
        source: ::image::ImageError,
    },
    /// The file is not a valid PFM.
    #[error("{}: not a valid PFM file: {message}", path.display())]
    InvalidPfm {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        message: String,
    },
    /// Tone mapping refused (an invalid exposure).
    #[error("{}: {source}", path.display())]
    Tonemap {
        /// The file.
        path: PathBuf,
        /// The underlying error.
        #[source]
        source: RenderError,
    },
    /// The image is empty or its pixel count does not match its size.
    #[error("{}: image {width}x{height} has {pixels} pixels; need a non-empty, consistent image", path.display())]
    InconsistentImage {
        /// The file.
        path: PathBuf,
        /// Declared width.
        width: u32,
        /// Declared height.
        height: u32,
        /// Actual number of pixels.
        pixels: usize,
    },
}

/// Image file formats.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ImageFormat {
    /// Tone-mapped 8-bit sRGB PNG.
    Png,
    /// Linear float OpenEXR.
    Exr,
    /// Linear float Portable Float Map.
    Pfm,
}

impl ImageFormat {
    /// The format named by `path`'s extension (case-insensitive).
    pub fn from_path(path: &Path) -> Result<Self, ImageError> {
        let extension = path
            .extension()
            .map(|e| e.to_string_lossy().to_ascii_lowercase())
            .unwrap_or_default();
        match extension.as_str() {
            "png" => Ok(Self::Png),
            "exr" => Ok(Self::Exr),
            "pfm" => Ok(Self::Pfm),
            _ => Err(ImageError::UnsupportedFormat {
                path: path.to_owned(),
                extension,
            }),
        }
    }
}

/// Image formats [`write_image`] writes, by file extension.
pub const EXTENSIONS: [&str; 3] = ["png", "exr", "pfm"];

/// Writes `image` in the format given by the extension of `path` (.png, .exr, .pfm, any
/// case). `exposure` applies to PNG only (see [`write_png`]).
pub fn write_image(
    path: impl AsRef<Path>,
    image: &Image,
    exposure: Option<f32>,
) -> Result<(), ImageError> {
    let path = path.as_ref();
    match ImageFormat::from_path(path)? {
        ImageFormat::Png => write_png(path, image, exposure),
        ImageFormat::Exr => write_exr(path, image),
        ImageFormat::Pfm => write_pfm(path, image),
    }
}

/// Writes a tone-mapped 8-bit sRGB PNG. `exposure`: linear factor on radiance, `None` for the
/// automatic exposure of [`tonemap::auto_exposure`].
pub fn write_png(
    path: impl AsRef<Path>,
    image: &Image,
    exposure: Option<f32>,
) -> Result<(), ImageError> {
    use ::image::ImageEncoder;
    let path = path.as_ref();
    check_image(path, image)?;
    let (bytes, _) = tonemap::tonemap(image, exposure).map_err(|source| ImageError::Tonemap {
        path: path.to_owned(),
        source,
    })?;
    write_atomically(path, |w| {
        ::image::codecs::png::PngEncoder::new(w)
            .write_image(
                &bytes,
                image.width,
                image.height,
                ::image::ExtendedColorType::Rgb8,
            )
            .map_err(|source| ImageError::Png {
                path: path.to_owned(),
                source,
            })
    })
}

/// Writes linear RGB f32 radiance as OpenEXR.
pub fn write_exr(path: impl AsRef<Path>, image: &Image) -> Result<(), ImageError> {
    use exr::image::write::WritableImage;
    let path = path.as_ref();
    check_image(path, image)?;
    let width = image.width as usize;
    let channels =
        exr::image::SpecificChannels::rgb(|exr::math::Vec2(x, y): exr::math::Vec2<usize>| {
            let p = image.pixels[y * width + x];
            (p[0], p[1], p[2])
        });
    let exr_image = exr::image::Image::from_encoded_channels(
        (width, image.height as usize),
        exr::image::Encoding::SMALL_LOSSLESS,
        channels,
    );
    write_atomically(path, |w| {
        exr_image
            .write()
            .to_buffered(w)
            .map_err(|source| ImageError::Exr {
                path: path.to_owned(),
                source,
            })
    })
}

/// Writes linear RGB f32 radiance as a little-endian PFM (bottom row first).
pub fn write_pfm(path: impl AsRef<Path>, image: &Image) -> Result<(), ImageError> {
    let path = path.as_ref();
    check_image(path, image)?;
    write_atomically(path, |w| {
        let io_err = |source| ImageError::Write {
            path: path.to_owned(),
            source,
        };
        write!(w, "PF\n{} {}\n-1\n", image.width, image.height).map_err(io_err)?;
        let mut row_bytes = Vec::with_capacity(image.width as usize * 12);
        for row in image.pixels.chunks_exact(image.width as usize).rev() {
            row_bytes.clear();
            row_bytes.extend(row.iter().flatten().flat_map(|c| c.to_le_bytes()));
            w.write_all(&row_bytes).map_err(io_err)?;
        }
        Ok(())
    })
}

/// Reads a PFM (`PF` colour or `Pf` grey, either byte order) into an image, row 0 at the top.
pub fn read_pfm(path: impl AsRef<Path>) -> Result<Image, ImageError> {
    let path = path.as_ref();
    let bytes = fs::read(path).map_err(|source| ImageError::Read {
        path: path.to_owned(),
        source,
    })?;
    parse_pfm(&bytes).map_err(|message| ImageError::InvalidPfm {
        path: path.to_owned(),
        message,
    })
}

/// Reads the first RGB(A) layer of an OpenEXR file (alpha is dropped), row 0 at the top.
pub fn read_exr(path: impl AsRef<Path>) -> Result<Image, ImageError> {
    let path = path.as_ref();
    let exr_image = exr::image::read::read_first_rgba_layer_from_file(
        path,
        |size, _| (size.width(), vec![[0f32; 3]; size.area()]),
        |(width, pixels): &mut (usize, Vec<[f32; 3]>),
         position: exr::math::Vec2<usize>,
         (r, g, b, _): (f32, f32, f32, f32)| {
            pixels[position.y() * *width + position.x()] = [r, g, b];
        },
    )
    .map_err(|source| match source {
        exr::error::Error::Io(source) => ImageError::Read {
            path: path.to_owned(),
            source,
        },
        source => ImageError::Exr {
            path: path.to_owned(),
            source,
        },
    })?;
    let size = exr_image.layer_data.size;
    let (_, pixels) = exr_image.layer_data.channel_data.pixels;
    let dimension = |d: usize| {
        u32::try_from(d).map_err(|_| ImageError::InconsistentImage {
            path: path.to_owned(),
            width: u32::MAX,
            height: u32::MAX,
            pixels: pixels.len(),
        })
    };
    Ok(Image {
        width: dimension(size.width())?,
        height: dimension(size.height())?,
        pixels,
    })
}

/// Refuses empty or inconsistent images before any file is created.
fn check_image(path: &Path, image: &Image) -> Result<(), ImageError> {
    if image.width == 0 || image.height == 0 || !image.is_consistent() {
        return Err(ImageError::InconsistentImage {
            path: path.to_owned(),
            width: image.width,
            height: image.height,
            pixels: image.pixels.len(),
        });
    }
    Ok(())
}

/// Runs `write` through [`crate::io::write_atomically`] (temporary file beside `path`,
/// synced, renamed on success, removed on failure), keeping `write`'s typed error.
fn write_atomically(
    path: &Path,
    write: impl FnOnce(&mut BufWriter<File>) -> Result<(), ImageError>,
) -> Result<(), ImageError> {
    // The shared helper speaks io::Error; park the typed error and hand it a placeholder.
    let mut failure = None;
    let result = super::write_atomically(path, |w| {
        write(w).map_err(|e| {
            failure = Some(e);
            io::Error::other("image encoding failed")
        })
    });
    match (result, failure) {
        (_, Some(e)) => Err(e),
        (Err(source), None) => Err(ImageError::Write {
            path: path.to_owned(),
            source,
        }),
        (Ok(()), None) => Ok(()),
    }
}

/// Parses PFM bytes; the error is a message without the path.
fn parse_pfm(bytes: &[u8]) -> Result<Image, String> {
    // Header: four whitespace-separated tokens (comment lines allowed), then exactly one
    // whitespace byte before the raster.
    let mut pos = 0;
    let mut tokens = Vec::with_capacity(4);
    while tokens.len() < 4 {
        while pos < bytes.len() && (bytes[pos].is_ascii_whitespace() || bytes[pos] == b'#') {
            if bytes[pos] == b'#' {
                while pos < bytes.len() && bytes[pos] != b'\n' {
                    pos += 1;
                }
            } else {
                pos += 1;
            }
        }
        let start = pos;
        while pos < bytes.len() && !bytes[pos].is_ascii_whitespace() && pos - start < 64 {
            pos += 1;
        }
        if start == pos {
            return Err("truncated header".into());
        }
        tokens.push(String::from_utf8_lossy(&bytes[start..pos]).into_owned());
    }
    if pos >= bytes.len() || !bytes[pos].is_ascii_whitespace() {
        return Err("no whitespace after the header".into());
    }
    let data = &bytes[pos + 1..];
    let channels = match tokens[0].as_str() {
        "PF" => 3,
        "Pf" => 1,
        other => return Err(format!("magic {other:?} is neither PF nor Pf")),
    };
    let dimension = |s: &str, what: &str| -> Result<u32, String> {
        match s.parse::<u32>() {
            Ok(d) if (1..=MAX_DIMENSION).contains(&d) => Ok(d),
            _ => Err(format!("{what} {s:?} is not in 1..={MAX_DIMENSION}")),
        }
    };
    let width = dimension(&tokens[1], "width")?;
    let height = dimension(&tokens[2], "height")?;
    let scale: f32 = tokens[3]
        .parse()
        .ok()
        .filter(|s: &f32| s.is_finite() && *s != 0.0)
        .ok_or_else(|| format!("scale {:?} is not a non-zero number", tokens[3]))?;
    let little_endian = scale < 0.0;
    let (w, h) = (width as usize, height as usize);
    let expected = w * h * channels * 4;
    if data.len() != expected {
        return Err(format!(
            "{width}x{height}x{channels} floats need {expected} bytes of data, found {}",
            data.len()
        ));
    }
    let value = |chunk: &[u8]| {
        let b = [chunk[0], chunk[1], chunk[2], chunk[3]];
        if little_endian {
            f32::from_le_bytes(b)
        } else {
            f32::from_be_bytes(b)
        }
    };
    let mut pixels = Vec::with_capacity(w * h);
    // The file's first row is the bottom of the image.
    for row in data.chunks_exact(w * channels * 4).rev() {
        for px in row.chunks_exact(channels * 4) {
            pixels.push(if channels == 3 {
                [value(&px[0..4]), value(&px[4..8]), value(&px[8..12])]
            } else {
                [value(px); 3]
            });
        }
    }
    Ok(Image {
        width,
        height,
        pixels,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A small image with distinct values per pixel and channel.
    fn sample_image(width: u32, height: u32) -> Image {
        let mut image = Image::new(width, height);
        for (i, p) in image.pixels.iter_mut().enumerate() {
            let v = i as f32 * 0.37 + 0.01;
            *p = [v, v * 2.0 + 1e-7, 1000.0 / (v + 1.0)];
        }
        image
    }

    fn files_in(dir: &Path) -> Vec<String> {
        let mut names: Vec<String> = fs::read_dir(dir)
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .collect();
        names.sort();
        names
    }

    #[test]
    fn pfm_round_trip_and_bottom_row_first() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("a.pfm");
        let image = sample_image(5, 3);
        write_pfm(&path, &image).unwrap();
        assert_eq!(read_pfm(&path).unwrap(), image);

        let bytes = fs::read(&path).unwrap();
        let header = b"PF\n5 3\n-1\n";
        assert_eq!(&bytes[..header.len()], header);
        let data = &bytes[header.len()..];
        assert_eq!(data.len(), 5 * 3 * 12);
        let float = |i: usize| f32::from_le_bytes(data[4 * i..4 * i + 4].try_into().unwrap());
        // The file starts with the image's bottom row and ends with its top row.
        assert_eq!(float(0), image.pixel(0, 2)[0]);
        assert_eq!(float(2 * 15), image.pixel(0, 0)[0]);
        assert_eq!(float(3 * 15 - 1), image.pixel(4, 0)[2]);

        // Big-endian grey PFM (positive scale) is read too.
        let mut grey = b"Pf\n2 1\n1.0\n".to_vec();
        grey.extend(1.5f32.to_be_bytes());
        grey.extend(2.5f32.to_be_bytes());
        let grey_path = dir.path().join("grey.pfm");
        fs::write(&grey_path, grey).unwrap();
        let read = read_pfm(&grey_path).unwrap();
        assert_eq!(read.pixels, vec![[1.5; 3], [2.5; 3]]);
    }

    #[test]
    fn malformed_pfm_is_an_error_naming_the_file() {
        let dir = tempfile::tempdir().unwrap();
        let cases: [&[u8]; 5] = [
            b"P6\n1 1\n255\n\0\0\0",
            b"PF\n2 2\n-1\n\0\0\0\0",
            b"PF\n0 2\n-1\n",
            b"PF\n1 1\n0\n\0\0\0\0\0\0\0\0\0\0\0\0",
            b"PF\n1",
        ];
        for (i, bytes) in cases.iter().enumerate() {
            let path = dir.path().join(format!("bad{i}.pfm"));
            fs::write(&path, bytes).unwrap();
            let err = read_pfm(&path).unwrap_err();
            assert!(matches!(err, ImageError::InvalidPfm { .. }), "{err}");
            assert!(err.to_string().contains(&format!("bad{i}.pfm")), "{err}");
        }
        let missing = read_pfm(dir.path().join("missing.pfm")).unwrap_err();
        assert!(matches!(missing, ImageError::Read { .. }), "{missing}");
    }

    #[test]
    fn exr_round_trip() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("a.exr");
        let image = sample_image(37, 21);
        write_exr(&path, &image).unwrap();
        assert_eq!(read_exr(&path).unwrap(), image);
        let err = read_exr(dir.path().join("missing.exr")).unwrap_err();
        assert!(err.to_string().contains("missing.exr"), "{err}");
    }

    #[test]
    fn png_is_8_bit_srgb_with_the_documented_exposure() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("a.png");
        let mut image = Image::new(4, 2);
        image.pixels[1] = [0.2, 0.001, 3.0];
        image.pixels[6] = [0.5, 0.5, 0.5];
        // Independent sRGB formula (f64): 12.92 v below 0.0031308, else 1.055 v^(1/2.4) - 0.055.
        let srgb8 = |linear: f64| {
            let v = linear.clamp(0.0, 1.0);
            let s = if v <= 0.003_130_8 {
                12.92 * v
            } else {
                1.055 * v.powf(1.0 / 2.4) - 0.055
            };
            (s * 255.0).round() as u8
        };
        write_png(&path, &image, Some(0.5)).unwrap();
        let decoded = ::image::load_from_memory(&fs::read(&path).unwrap()).unwrap();
        assert_eq!(decoded.color(), ::image::ColorType::Rgb8);
        let rgb = decoded.to_rgb8();
        assert_eq!(rgb.dimensions(), (4, 2));
        let expected = [srgb8(0.1), srgb8(0.0005), srgb8(1.5)];
        assert_eq!(rgb.get_pixel(1, 0).0, expected);
        assert_eq!(expected, [89, 2, 255]);
        assert_eq!(rgb.get_pixel(2, 1).0, [srgb8(0.25); 3]);
        assert_eq!(rgb.get_pixel(0, 0).0, [0; 3]);

        // Automatic: the 99th-percentile luminance maps to 0.9 (here, with two lit pixels,
        // the brighter one).
        write_png(&path, &image, None).unwrap();
        let rgb = ::image::open(&path).unwrap().to_rgb8();
        let k = 0.9 / crate::render::tonemap::luminance([0.5; 3]) as f64;
        assert_eq!(rgb.get_pixel(2, 1).0, [srgb8(0.5 * k); 3]);
        assert_eq!(rgb.get_pixel(2, 1).0, [243; 3]);

        let err = write_png(&path, &image, Some(f32::NAN)).unwrap_err();
        assert!(matches!(err, ImageError::Tonemap { .. }), "{err}");
    }

    #[test]
    fn write_image_dispatches_on_extension_without_leaving_temporary_files() {
        let dir = tempfile::tempdir().unwrap();
        let image = sample_image(6, 4);
        for name in ["x.PNG", "x.Exr", "x.pfm"] {
            write_image(dir.path().join(name), &image, None).unwrap();
        }
        assert_eq!(read_pfm(dir.path().join("x.pfm")).unwrap(), image);
        assert_eq!(read_exr(dir.path().join("x.Exr")).unwrap(), image);
        assert!(::image::open(dir.path().join("x.PNG")).is_ok());
        // Overwriting works and leaves the same set of files.
        write_image(dir.path().join("x.pfm"), &sample_image(2, 2), None).unwrap();
        assert_eq!(read_pfm(dir.path().join("x.pfm")).unwrap().width, 2);
        assert_eq!(files_in(dir.path()), ["x.Exr", "x.PNG", "x.pfm"]);

        for name in ["x.bmp", "noextension"] {
            let err = write_image(dir.path().join(name), &image, None).unwrap_err();
            assert!(matches!(err, ImageError::UnsupportedFormat { .. }), "{err}");
            assert!(err.to_string().contains(name), "{err}");
        }
        // An inconsistent image is refused before anything is created.
        let mut broken = image.clone();
        broken.pixels.pop();
        assert!(write_image(dir.path().join("y.exr"), &broken, None).is_err());
        assert_eq!(files_in(dir.path()), ["x.Exr", "x.PNG", "x.pfm"]);
    }

    #[test]
    fn writing_into_a_missing_directory_fails_and_leaves_no_file() {
        let dir = tempfile::tempdir().unwrap();
        let missing = dir.path().join("no_such_dir");
        let image = sample_image(3, 3);
        for name in ["a.png", "a.exr", "a.pfm"] {
            let path = missing.join(name);
            let err = write_image(&path, &image, None).unwrap_err();
            assert!(matches!(err, ImageError::Write { .. }), "{err}");
            assert!(err.to_string().contains(&*path.to_string_lossy()), "{err}");
            assert!(!path.exists());
        }
        assert!(!missing.exists());
        assert!(files_in(dir.path()).is_empty());
    }

    #[test]
    fn failure_after_creating_the_temporary_file_removes_it() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("out.pfm");
        fs::write(&path, b"old").unwrap();
        let err = write_atomically(&path, |w| {
            w.write_all(b"partial").unwrap();
            Err(ImageError::Write {
                path: path.clone(),
                source: io::Error::other("simulated failure"),
            })
        })
        .unwrap_err();
        assert!(err.to_string().contains("simulated failure"));
        // The previous file is untouched and no temporary file remains.
        assert_eq!(fs::read(&path).unwrap(), b"old");
        assert_eq!(files_in(dir.path()), ["out.pfm"]);
    }
}
