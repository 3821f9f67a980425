//! CDR (little-endian XCDR1): a reader and a writer of fields in order, each aligned to its size.

use super::msgs::{Header, Stamp};
use crate::error::{Error, Result};

/// Reads CDR fields in order, tracking alignment.
pub struct CdrReader<'a> {
    buf: &'a [u8],
    pos: usize,
}

impl<'a> CdrReader<'a> {
    /// A reader over one serialised message.
    ///
    /// # Errors
    /// Fewer than 4 bytes, or an encapsulation other than little-endian CDR.
    pub fn new(buf: &'a [u8]) -> Result<Self> {
        match buf {
            [0, 1, _, _, ..] => Ok(CdrReader { buf, pos: 4 }),
            [0, 0, _, _, ..] => Err(Error::Invalid(
                "big-endian CDR is not supported (ROS 2 writes little-endian)".into(),
            )),
            [a, b, _, _, ..] => Err(Error::Invalid(format!(
                "not CDR: encapsulation {a:#04x} {b:#04x} (expected 0x00 0x01)"
            ))),
            _ => Err(Error::Invalid(format!(
                "a CDR message of {} bytes is too short",
                buf.len()
            ))),
        }
    }

    fn take(&mut self, n: usize, align: usize) -> Result<&'a [u8]> {
        // Alignment counts from after the 4-byte header.
        let body = self.pos - 4;
        let start = self.pos + (align - body % align) % align;
        let end = start
            .checked_add(n)
            .filter(|e| *e <= self.buf.len())
            .ok_or_else(|| {
                Error::Invalid(format!(
                    "the message ends early: {n} more bytes needed at offset {start} of {}",
                    self.buf.len()
                ))
            })?;
        self.pos = end;
        Ok(&self.buf[start..end])
    }

    fn array<const N: usize>(&mut self, align: usize) -> Result<[u8; N]> {
        Ok(self.take(N, align)?.try_into().expect("N bytes"))
    }

    /// A u8.
    pub fn u8(&mut self) -> Result<u8> {
        Ok(self.take(1, 1)?[0])
    }
    /// A u32.
    pub fn u32(&mut self) -> Result<u32> {
        Ok(u32::from_le_bytes(self.array(4)?))
    }
    /// An i32.
    pub fn i32(&mut self) -> Result<i32> {
        Ok(i32::from_le_bytes(self.array(4)?))
    }
    /// An f32.
    pub fn f32(&mut self) -> Result<f32> {
        Ok(f32::from_le_bytes(self.array(4)?))
    }
    /// An f64.
    pub fn f64(&mut self) -> Result<f64> {
        Ok(f64::from_le_bytes(self.array(8)?))
    }

    /// A sequence length, refused when the rest of the message cannot hold that many elements.
    pub(super) fn len(&mut self, element: usize) -> Result<usize> {
        let n = self.u32()? as usize;
        let left = self.buf.len() - self.pos;
        if n.saturating_mul(element) > left {
            return Err(Error::Invalid(format!(
                "a sequence of {n} elements does not fit the {left} bytes left"
            )));
        }
        Ok(n)
    }

    /// A string.
    pub fn string(&mut self) -> Result<String> {
        let n = self.len(1)?;
        let bytes = self.take(n, 1)?;
        let text = bytes.strip_suffix(&[0]).unwrap_or(bytes);
        String::from_utf8(text.to_vec()).map_err(|_| Error::Invalid("a string is not UTF-8".into()))
    }
    /// A `uint8[]`.
    pub fn bytes(&mut self) -> Result<Vec<u8>> {
        let n = self.len(1)?;
        Ok(self.take(n, 1)?.to_vec())
    }
    /// A `float32[]`.
    pub fn f32s(&mut self) -> Result<Vec<f32>> {
        let n = self.len(4)?;
        (0..n).map(|_| self.f32()).collect()
    }
    /// A `float64[]`.
    pub fn f64s(&mut self) -> Result<Vec<f64>> {
        let n = self.len(8)?;
        (0..n).map(|_| self.f64()).collect()
    }
    /// A `float64[N]`.
    pub fn f64_array<const N: usize>(&mut self) -> Result<[f64; N]> {
        let mut out = [0.0; N];
        for v in &mut out {
            *v = self.f64()?;
        }
        Ok(out)
    }

    /// A `std_msgs/msg/Header`.
    pub fn header(&mut self) -> Result<Header> {
        Ok(Header {
            stamp: Stamp {
                sec: self.i32()?,
                nanosec: self.u32()?,
            },
            frame_id: self.string()?,
        })
    }
}

/// Writes CDR fields in order (little-endian, with the encapsulation header).
pub struct CdrWriter {
    buf: Vec<u8>,
}

impl Default for CdrWriter {
    fn default() -> Self {
        CdrWriter::new()
    }
}

impl CdrWriter {
    /// An empty message.
    pub fn new() -> Self {
        CdrWriter {
            buf: vec![0, 1, 0, 0],
        }
    }
    fn align(&mut self, n: usize) {
        while !(self.buf.len() - 4).is_multiple_of(n) {
            self.buf.push(0);
        }
    }
    /// A u8.
    pub fn u8(&mut self, v: u8) {
        self.buf.push(v);
    }
    /// A u32.
    pub fn u32(&mut self, v: u32) {
        self.align(4);
        self.buf.extend_from_slice(&v.to_le_bytes());
    }
    /// An i32.
    pub fn i32(&mut self, v: i32) {
        self.align(4);
        self.buf.extend_from_slice(&v.to_le_bytes());
    }
    /// An f32.
    pub fn f32(&mut self, v: f32) {
        self.align(4);
        self.buf.extend_from_slice(&v.to_le_bytes());
    }
    /// An f64.
    pub fn f64(&mut self, v: f64) {
        self.align(8);
        self.buf.extend_from_slice(&v.to_le_bytes());
    }
    /// A string.
    pub fn string(&mut self, s: &str) {
        self.u32(s.len() as u32 + 1);
        self.buf.extend_from_slice(s.as_bytes());
        self.buf.push(0);
    }
    /// A `uint8[]`.
    pub fn bytes(&mut self, b: &[u8]) {
        self.u32(b.len() as u32);
        self.buf.extend_from_slice(b);
    }
    /// A `float32[]`.
    pub fn f32s(&mut self, v: &[f32]) {
        self.u32(v.len() as u32);
        v.iter().for_each(|x| self.f32(*x));
    }
    /// A `float64[]`.
    pub fn f64s(&mut self, v: &[f64]) {
        self.u32(v.len() as u32);
        v.iter().for_each(|x| self.f64(*x));
    }
    /// A `std_msgs/msg/Header`.
    pub fn header(&mut self, h: &Header) {
        self.i32(h.stamp.sec);
        self.u32(h.stamp.nanosec);
        self.string(&h.frame_id);
    }
    /// The message.
    pub fn finish(self) -> Vec<u8> {
        self.buf
    }
}
