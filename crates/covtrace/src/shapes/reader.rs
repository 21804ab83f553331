//! Bounds-checked little/big endian reading of binary mesh files.
use crate::error::{Error, Result};

pub struct Reader<'a> {
    pub data: &'a [u8],
    pub pos: usize,
    /// Names the source in error messages ("bunny.ply", "sponza.serialized shape 3").
    pub what: &'a str,
    pub big_endian: bool,
}

impl<'a> Reader<'a> {
    pub fn new(data: &'a [u8], what: &'a str, big_endian: bool) -> Reader<'a> {
        Reader { data, pos: 0, what, big_endian }
    }
    pub fn remaining(&self) -> usize {
        self.data.len() - self.pos
    }
    pub fn bytes(&mut self, n: usize, for_what: &str) -> Result<&'a [u8]> {
        if n > self.remaining() {
            return Err(Error::new(format!(
                "{}: truncated at byte {} while reading {} ({} bytes needed, {} left)",
                self.what,
                self.pos,
                for_what,
                n,
                self.remaining()
            )));
        }
        let s = &self.data[self.pos..self.pos + n];
        self.pos += n;
        Ok(s)
    }
    fn arr<const N: usize>(&mut self, for_what: &str) -> Result<[u8; N]> {
        let mut a: [u8; N] = self.bytes(N, for_what)?.try_into().map_err(|_| Error::new("internal: slice size"))?;
        if self.big_endian {
            a.reverse();
        }
        Ok(a)
    }
    pub fn u8(&mut self, w: &str) -> Result<u8> {
        Ok(self.arr::<1>(w)?[0])
    }
    pub fn u16(&mut self, w: &str) -> Result<u16> {
        Ok(u16::from_le_bytes(self.arr(w)?))
    }
    pub fn u32(&mut self, w: &str) -> Result<u32> {
        Ok(u32::from_le_bytes(self.arr(w)?))
    }
    pub fn u64(&mut self, w: &str) -> Result<u64> {
        Ok(u64::from_le_bytes(self.arr(w)?))
    }
    pub fn i8(&mut self, w: &str) -> Result<i8> {
        Ok(self.u8(w)? as i8)
    }
    pub fn i16(&mut self, w: &str) -> Result<i16> {
        Ok(self.u16(w)? as i16)
    }
    pub fn i32(&mut self, w: &str) -> Result<i32> {
        Ok(self.u32(w)? as i32)
    }
    pub fn f32(&mut self, w: &str) -> Result<f32> {
        Ok(f32::from_bits(self.u32(w)?))
    }
    pub fn f64(&mut self, w: &str) -> Result<f64> {
        Ok(f64::from_bits(self.u64(w)?))
    }
}
