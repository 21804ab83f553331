//! From a predicted sample density per pixel (eq. 5.6, possibly below one) to an integer sample count
//! per pixel: clamped to [min, max], then rounded up or down at random with the probability that keeps
//! the expected count equal to the density (unbiased stochastic rounding, a pure function of the seed
//! and the pixel so the allocation does not depend on the thread count). Or counts fixed in advance
//! ([`FixedCounts`], the `spp_map` parameter: an oracle for the allocation rule).
use crate::error::{Error, Result};
use crate::samplers::hash::{key, pixel_key, to_unit};
use std::path::{Path, PathBuf};

/// Sample counts for `density` (row-major, `width` pixels per row).
pub fn allocate(density: &[f64], width: u32, min_spp: u32, max_spp: u32, seed: u64) -> Vec<u32> {
    let (lo, hi) = (min_spp.min(max_spp) as f64, max_spp.max(min_spp) as f64);
    density
        .iter()
        .enumerate()
        .map(|(i, &d)| {
            let d = if d.is_finite() { d.clamp(lo, hi) } else { hi };
            let base = d.floor();
            let frac = d - base;
            let px = [(i as u32) % width.max(1), (i as u32) / width.max(1)];
            let u = to_unit(key(pixel_key(seed ^ 0xa11c_a7e5, px), 0, 0) as u32) as f64;
            (base as u32 + (u < frac) as u32).min(hi as u32)
        })
        .collect()
}

/// Per-pixel sample counts fixed in advance (`spp_map`): the render takes exactly these, whatever its samples.
#[derive(Clone, Debug)]
pub struct FixedCounts {
    pub path: PathBuf,
    pub width: u32,
    pub height: u32,
    /// Row-major, each at least 1.
    pub counts: Vec<u32>,
}

impl FixedCounts {
    /// Reads the counts from an image's `spp` channel (so a `covariance_adaptive` render's EXR serves as is) or from its
    /// only channel; every value must be a whole number of at least 1.
    pub fn read(path: &Path) -> Result<FixedCounts> {
        let img = crate::film::image_io::read_image(path)?;
        let fail = |m: String| Error::new(format!("spp_map '{}': {}", path.display(), m));
        let c = match (img.channel_index("spp"), img.channels.len()) {
            (Some(c), _) => c,
            (None, 1) => 0,
            (None, _) => return Err(fail(format!("expected a channel 'spp' or a single channel, found {:?}", img.channels))),
        };
        let nc = img.channels.len();
        let counts = (0..(img.width * img.height) as usize)
            .map(|i| {
                let v = img.data[i * nc + c];
                if v >= 1.0 && v <= (1u32 << 24) as f32 && v.fract() == 0.0 {
                    Ok(v as u32)
                } else {
                    let (x, y) = (i as u32 % img.width, i as u32 / img.width);
                    Err(fail(format!("pixel ({x}, {y}) has {v}: counts must be whole numbers in [1, 2^24]")))
                }
            })
            .collect::<Result<Vec<u32>>>()?;
        Ok(FixedCounts { path: path.to_path_buf(), width: img.width, height: img.height, counts })
    }

    /// The counts of the crop window (`offset`, `size`) of a film `full` pixels wide and high: the map is the crop's size
    /// or the full film's.
    pub fn for_crop(&self, full: [u32; 2], offset: [u32; 2], size: [u32; 2]) -> Result<Vec<u32>> {
        if [self.width, self.height] == size {
            return Ok(self.counts.clone());
        }
        if [self.width, self.height] != full {
            return Err(Error::new(format!(
                "spp_map '{}' is {}x{}; expected the film's {}x{} or its crop window's {}x{}",
                self.path.display(),
                self.width,
                self.height,
                full[0],
                full[1],
                size[0],
                size[1]
            )));
        }
        let w = self.width as usize;
        Ok((0..size[1]).flat_map(|y| (0..size[0]).map(move |x| ((offset[1] + y) as usize, (offset[0] + x) as usize))).map(|(y, x)| self.counts[y * w + x]).collect())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn whole_densities_are_taken_exactly() {
        let counts: Vec<f64> = (0..500).map(|i| (1 + (i * 37) % 1000) as f64).collect();
        let n = allocate(&counts, 25, 0, u32::MAX, 9);
        assert!(n.iter().zip(&counts).all(|(&a, &b)| a as f64 == b));
    }

    #[test]
    fn a_map_is_cut_to_the_crop_window_and_a_wrong_size_is_named() {
        let m = FixedCounts { path: "m.exr".into(), width: 4, height: 3, counts: (1..=12).collect() };
        assert_eq!(m.for_crop([4, 3], [1, 1], [2, 2]).unwrap(), vec![6, 7, 10, 11]);
        assert_eq!(m.for_crop([8, 6], [0, 0], [4, 3]).unwrap(), m.counts, "the crop's own size");
        let e = m.for_crop([8, 6], [0, 0], [2, 2]).unwrap_err().to_string();
        assert!(e.contains("'m.exr' is 4x3; expected the film's 8x6 or its crop window's 2x2"), "{e}");
    }

    #[test]
    fn counts_stay_within_one_of_the_clamped_density_and_keep_the_total() {
        let w = 200u32;
        let density: Vec<f64> = (0..w * 100).map(|i| 0.05 * (i % 97) as f64 + if i % 13 == 0 { 1e9 } else { 0.0 }).collect();
        let n = allocate(&density, w, 0, 64, 3);
        let mut expect = 0.0;
        for (d, &c) in density.iter().zip(&n) {
            let dc = d.clamp(0.0, 64.0);
            expect += dc;
            assert!((c as f64) >= dc.floor() && (c as f64) <= dc.ceil(), "{d} -> {c}");
        }
        // Sum of independent Bernoulli roundings: variance ≤ N/4; 6σ bound (≈ 1e-9 false failure).
        let total: f64 = n.iter().map(|&c| c as f64).sum();
        let sd = (density.len() as f64 / 4.0).sqrt();
        assert!((total - expect).abs() < 6.0 * sd, "{total} vs {expect}");
        assert_eq!(allocate(&[f64::NAN, -1.0], 2, 1, 8, 0), vec![8, 1], "non-finite → max, negative → min");
        assert_eq!(n, allocate(&density, w, 0, 64, 3), "deterministic");
    }
}
