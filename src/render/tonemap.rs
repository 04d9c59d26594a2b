//! Tone mapping: linear radiance to 8-bit sRGB.
//!
//! ```text
//! v    = clamp(k * L, 0, 1)                       per channel, k = exposure
//! srgb = 12.92 v                   if v <= 0.0031308
//!        1.055 v^(1/2.4) - 0.055   otherwise      (IEC 61966-2-1, exact piecewise form)
//! byte = round(255 * srgb)
//! ```
//!
//! The exposure `k` is a linear factor on radiance in W/(m^2 sr) (not stops). Automatic
//! exposure ([`auto_exposure`]) picks `k` so that the 99th percentile of the luminance
//! `Y = 0.2126 R + 0.7152 G + 0.0722 B` (Rec. 709 / sRGB primaries) over the pixels that are not
//! black maps to 0.9 before the transfer: background and back sides (radiance 0) do not count,
//! and the brightest 1 % (typically light sources) may clip. Clipping is per channel (no hue
//! preservation): it keeps what EXR holds and PNG shows aligned.

use super::{Image, RenderError};

/// Luminance percentile that automatic exposure maps to [`AUTO_EXPOSURE_TARGET`].
pub const AUTO_EXPOSURE_PERCENTILE: f32 = 0.99;
/// Linear display value the percentile maps to (before the sRGB transfer).
pub const AUTO_EXPOSURE_TARGET: f32 = 0.9;

/// Luminance of linear sRGB / Rec. 709 RGB.
pub fn luminance(rgb: [f32; 3]) -> f32 {
    0.2126 * rgb[0] + 0.7152 * rgb[1] + 0.0722 * rgb[2]
}

/// The automatic exposure factor for `image` (see the module doc); 1 if no pixel has positive
/// finite luminance.
pub fn auto_exposure(image: &Image) -> f32 {
    let mut lum: Vec<f32> = image
        .pixels
        .iter()
        .map(|&p| luminance(p))
        .filter(|y| y.is_finite() && *y > 0.0)
        .collect();
    if lum.is_empty() {
        return 1.0;
    }
    // Nearest-rank percentile: the smallest value with at least 99 % of the pixels at or below.
    let rank = (AUTO_EXPOSURE_PERCENTILE * lum.len() as f32).ceil() as usize;
    let index = rank.clamp(1, lum.len()) - 1;
    let (_, &mut y, _) = lum.select_nth_unstable_by(index, f32::total_cmp);
    AUTO_EXPOSURE_TARGET / y
}

/// Checks an explicit exposure: finite and > 0.
pub fn check_exposure(exposure: Option<f32>) -> Result<(), RenderError> {
    match exposure {
        Some(k) if !(k.is_finite() && k > 0.0) => Err(RenderError::InvalidExposure(k)),
        _ => Ok(()),
    }
}

/// The exposure to use: the explicit one (checked), else [`auto_exposure`].
pub fn resolve_exposure(image: &Image, exposure: Option<f32>) -> Result<f32, RenderError> {
    check_exposure(exposure)?;
    Ok(exposure.unwrap_or_else(|| auto_exposure(image)))
}

/// The sRGB transfer function (encoding) of a linear value in [0, 1].
pub fn srgb_encode(linear: f32) -> f32 {
    if linear <= 0.003_130_8 {
        12.92 * linear
    } else {
        1.055 * linear.powf(1.0 / 2.4) - 0.055
    }
}

/// The sRGB transfer function inverted (decoding): an encoded value in [0, 1] to linear.
pub fn srgb_decode(encoded: f32) -> f32 {
    if encoded <= 0.040_45 {
        encoded / 12.92
    } else {
        ((encoded + 0.055) / 1.055).powf(2.4)
    }
}

/// One channel's linear display value: scaled by the exposure and clamped to [0, 1]; NaN
/// gives 0. [`to_srgb8`] encodes and quantizes it.
pub fn display_linear(linear: f32, exposure: f32) -> f32 {
    let v = (linear * exposure).clamp(0.0, 1.0);
    if v.is_nan() {
        0.0
    } else {
        v
    }
}

/// One channel: scale, clamp, encode, quantize. NaN gives 0.
pub fn to_srgb8(linear: f32, exposure: f32) -> u8 {
    (srgb_encode(display_linear(linear, exposure)) * 255.0).round() as u8
}

/// Tone-maps `image` to 8-bit sRGB, RGB interleaved, row 0 at the top; also returns the
/// exposure used.
pub fn tonemap(image: &Image, exposure: Option<f32>) -> Result<(Vec<u8>, f32), RenderError> {
    let k = resolve_exposure(image, exposure)?;
    let bytes = image
        .pixels
        .iter()
        .flat_map(|p| p.map(|c| to_srgb8(c, k)))
        .collect();
    Ok((bytes, k))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn srgb_transfer_matches_the_standard() {
        assert_eq!(srgb_encode(0.0), 0.0);
        assert!((srgb_encode(1.0) - 1.0).abs() < 1e-6);
        // Both pieces meet at the threshold (continuity to ~1e-7).
        let t = 0.003_130_8f32;
        assert!((12.92 * t - (1.055 * t.powf(1.0 / 2.4) - 0.055)).abs() < 1e-6);
        // Mid grey 0.18 encodes to 0.4614 (tabulated value).
        assert!((srgb_encode(0.18) - 0.461_356).abs() < 1e-5);
        assert_eq!(to_srgb8(0.5, 1.0), 188);
        assert_eq!(to_srgb8(0.001, 1.0), 3); // linear segment: 12.92e-3 * 255 = 3.29
        assert_eq!(to_srgb8(7.0, 1.0), 255);
        assert_eq!(to_srgb8(-1.0, 1.0), 0);
        assert_eq!(to_srgb8(f32::NAN, 1.0), 0);
        assert_eq!(to_srgb8(0.25, 2.0), 188);
        // Decoding inverts encoding at every 8-bit code; code 188 is linear 0.502886.
        for c in 0..=255u8 {
            assert_eq!(to_srgb8(srgb_decode(c as f32 / 255.0), 1.0), c);
        }
        assert!((srgb_decode(188.0 / 255.0) - 0.502_886).abs() < 1e-6);
        assert!((srgb_decode(0.461_356) - 0.18).abs() < 1e-5);
    }

    #[test]
    fn srgb_decode_inverts_encode() {
        // 8-bit mid value 128 decodes to 0.21586 (tabulated); both pieces invert exactly.
        assert!((srgb_decode(128.0 / 255.0) - 0.215_861).abs() < 1e-5);
        for v in [0.0, 0.002, 0.003_130_8, 0.01, 0.18, 0.5, 1.0] {
            assert!(
                (srgb_decode(srgb_encode(v)) - v).abs() < 1e-6 * (1.0 + v),
                "{v}"
            );
        }
        assert_eq!(display_linear(f32::NAN, 1.0), 0.0);
        assert_eq!(display_linear(0.3, 2.0), 0.6);
        assert_eq!(display_linear(0.3, 4.0), 1.0);
    }

    #[test]
    fn auto_exposure_maps_the_99th_percentile_to_0_9_ignoring_black() {
        // 1000 lit pixels of luminance 1..=1000 (grey), 500 black ones.
        let mut image = Image::new(1500, 1);
        for (i, p) in image.pixels.iter_mut().take(1000).enumerate() {
            *p = [(i + 1) as f32; 3];
        }
        // Nearest rank: ceil(0.99 * 1000) = 990th smallest = 990.
        let k = auto_exposure(&image);
        assert!((k - 0.9 / 990.0).abs() < 1e-9, "{k}");
        assert_eq!(auto_exposure(&Image::new(4, 4)), 1.0);
        let (bytes, used) = tonemap(&image, None).unwrap();
        assert_eq!(used, k);
        assert_eq!(bytes.len(), 1500 * 3);
        assert_eq!(bytes[989 * 3], to_srgb8(0.9, 1.0));
        assert_eq!(bytes[999 * 3], to_srgb8(1000.0 * 0.9 / 990.0, 1.0));
        assert_eq!(tonemap(&image, Some(1.0)).unwrap().0[999 * 3], 255);
        assert!(matches!(
            tonemap(&image, Some(-1.0)),
            Err(RenderError::InvalidExposure(_))
        ));
    }
}
