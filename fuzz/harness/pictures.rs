//! PNG files for the `alpha_mask` target's seeds and the tests: a small valid picture, and
//! one whose header claims another size (its checksum right, so only the size is wrong).

#![allow(dead_code)]

#[path = "input.rs"]
mod input;

/// A `width`×`height` RGBA picture as PNG bytes, its alpha a diagonal gradient.
pub fn png(width: u32, height: u32) -> Vec<u8> {
    let picture = image::RgbaImage::from_fn(width, height, |x, y| {
        image::Rgba([
            200,
            150,
            100,
            ((x + y) * 255 / (width + height).max(1)) as u8,
        ])
    });
    let mut bytes = Vec::new();
    image::DynamicImage::ImageRgba8(picture)
        .write_to(
            &mut std::io::Cursor::new(&mut bytes),
            image::ImageFormat::Png,
        )
        .expect("a small picture encodes");
    bytes
}

/// `png` with its header (IHDR, the first chunk) saying `width`×`height`, the chunk's CRC
/// made right.
pub fn with_claimed_size(png: &[u8], width: u32, height: u32) -> Vec<u8> {
    let mut bytes = png.to_vec();
    // Signature (8), then IHDR's length (4), type (4), width (4), height (4), 5 more bytes of
    // data, and the CRC of type and data.
    assert_eq!(&bytes[12..16], b"IHDR");
    bytes[16..20].copy_from_slice(&width.to_be_bytes());
    bytes[20..24].copy_from_slice(&height.to_be_bytes());
    let crc = input::crc32(&bytes[12..29]);
    bytes[29..33].copy_from_slice(&crc.to_be_bytes());
    bytes
}
