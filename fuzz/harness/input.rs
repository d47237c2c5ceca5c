//! Reading a fuzz input as a stream of values: each read takes the next bytes, and an input
//! that has run out reads as zeros, so every input is a valid stream.

#![allow(dead_code)]

/// The unread rest of a fuzz input.
pub struct Input<'a>(pub &'a [u8]);

impl Input<'_> {
    /// The next `N` bytes, zero-filled past the end.
    pub fn bytes<const N: usize>(&mut self) -> [u8; N] {
        let mut out = [0u8; N];
        let n = N.min(self.0.len());
        out[..n].copy_from_slice(&self.0[..n]);
        self.0 = &self.0[n..];
        out
    }

    /// The next byte.
    pub fn u8(&mut self) -> u8 {
        self.bytes::<1>()[0]
    }

    /// The next byte's lowest bit.
    pub fn flag(&mut self) -> bool {
        self.u8() & 1 == 1
    }

    /// The next 2 bytes, little-endian.
    pub fn u16(&mut self) -> u16 {
        u16::from_le_bytes(self.bytes())
    }

    /// The next 4 bytes, little-endian.
    pub fn u32(&mut self) -> u32 {
        u32::from_le_bytes(self.bytes())
    }

    /// The next 4 bytes as an `f32`'s bits: any value, NaNs and infinities included.
    pub fn f32(&mut self) -> f32 {
        f32::from_bits(self.u32())
    }

    /// Whether any byte is left.
    pub fn is_empty(&self) -> bool {
        self.0.is_empty()
    }
}

/// CRC-32 (IEEE, as PNG and the snapshot header use it), bit by bit: the harnesses need no
/// dependency of their own for it.
pub fn crc32(bytes: &[u8]) -> u32 {
    let mut crc = !0u32;
    for &b in bytes {
        crc ^= u32::from(b);
        for _ in 0..8 {
            crc = (crc >> 1) ^ (0xEDB8_8320 & (crc & 1).wrapping_neg());
        }
    }
    !crc
}
