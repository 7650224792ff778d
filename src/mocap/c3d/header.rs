//! The C3D header block and the processor type that fixes the file's byte order and floats.

/// The size of a header or parameter block.
pub(super) const BLOCK: u64 = 512;
/// The C3D key, byte 1 of the header.
pub(super) const KEY: u8 = 0x50;

/// The processor type a C3D file was written on, which fixes its byte order and float format.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
pub enum Processor {
    /// Little-endian, IEEE floats.
    Intel,
    /// Little-endian integers, VAX/DEC floats.
    Dec,
    /// Big-endian, IEEE floats (MIPS/SGI).
    Mips,
}

impl Processor {
    pub(super) fn from_code(code: u8) -> Option<Processor> {
        match code {
            84 => Some(Processor::Intel),
            85 => Some(Processor::Dec),
            86 => Some(Processor::Mips),
            _ => None,
        }
    }

    #[inline]
    pub(super) fn u16(self, b: &[u8]) -> u16 {
        match self {
            Processor::Mips => u16::from_be_bytes([b[0], b[1]]),
            _ => u16::from_le_bytes([b[0], b[1]]),
        }
    }

    #[inline]
    pub(super) fn i16(self, b: &[u8]) -> i16 {
        self.u16(b) as i16
    }

    #[inline]
    pub(super) fn f32(self, b: &[u8]) -> f32 {
        match self {
            Processor::Intel => f32::from_le_bytes([b[0], b[1], b[2], b[3]]),
            Processor::Mips => f32::from_be_bytes([b[0], b[1], b[2], b[3]]),
            Processor::Dec => dec_f32([b[0], b[1], b[2], b[3]]),
        }
    }
}

/// Converts a VAX F-float (as stored in DEC C3D files) to IEEE: swap the 16-bit halves, then the
/// exponent bias is 2 larger and the implied fraction one bit shifted, i.e. a factor of 4.
#[inline]
pub(super) fn dec_f32(b: [u8; 4]) -> f32 {
    if b[0] == 0 && b[1] == 0 && b[2] == 0 && b[3] == 0 {
        return 0.0;
    }
    f32::from_le_bytes([b[2], b[3], b[0], b[1]]) * 0.25
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn dec_floats_convert() {
        // 1.0 in VAX F-float is 0x4080 0x0000 (word order swapped against IEEE's 0x3f800000 * 4).
        assert_eq!(dec_f32([0x80, 0x40, 0, 0]), 1.0);
        assert_eq!(dec_f32([0x80, 0xc0, 0, 0]), -1.0);
        assert_eq!(dec_f32([0; 4]), 0.0);
    }
}
