//! Samplers: deterministic sample values for each (seed, pixel, sample index, dimension).
//!
//! Every value is a pure function of that tuple (no state carried between samples other than
//! the dimension counter), so an image does not depend on the thread count or the tile order.
//! One file per XML type; `Sampler` dispatches with a `match`, never a trait object.
pub mod hash;
pub mod independent;
pub mod ldsampler;
pub mod multijitter;
pub mod paddedsobol;
pub mod stratified;

use crate::error::{Error, Result};
use crate::math::{vec2, Vec2};
use crate::scene::props::Node;

/// Largest f32 below 1.
pub const ONE_MINUS_EPSILON: f32 = 1.0 - f32::EPSILON / 2.0;

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum SamplerKind {
    Independent,
    Stratified { jitter: bool },
    MultiJitter { jitter: bool },
    LowDiscrepancy,
    /// Progressive: every prefix of a pixel's samples is stratified (`paddedsobol`).
    PaddedSobol,
}

impl SamplerKind {
    pub fn name(&self) -> &'static str {
        match self {
            SamplerKind::Independent => "independent",
            SamplerKind::Stratified { .. } => "stratified",
            SamplerKind::MultiJitter { .. } => "multijitter",
            SamplerKind::LowDiscrepancy => "ldsampler",
            SamplerKind::PaddedSobol => "paddedsobol",
        }
    }
}

pub const SUPPORTED: &[&str] = &["independent", "stratified", "multijitter", "ldsampler", "paddedsobol"];

#[derive(Clone, Debug)]
pub struct Sampler {
    kind: SamplerKind,
    /// Effective samples per pixel (some kinds round the requested count up).
    sample_count: u32,
    /// Stratification grid (stratified, multijitter); [spp, 1] otherwise.
    res: [u32; 2],
    seed: u64,
    pixel_key: u64,
    /// Key of the current (pixel, sample index): `independent`'s stream.
    sample_key: u64,
    sample_index: u32,
    dim: u32,
    /// `ldsampler`'s and `paddedsobol`'s per-dimension seeds of the pixel `ld_cache_key` (dimension d valid where bit d
    /// of `ld_cached` is set): a pixel's samples are drawn one after the other, so each of its first
    /// dimensions' seeds is hashed once per pixel instead of once per value.
    ld_seeds: [ldsampler::DimSeeds; LD_CACHED],
    ld_cached: u64,
    ld_cache_key: u64,
    /// `ldsampler`'s index shuffle of `sample_count`.
    ld_shuffle: hash::Pow2Permutation,
}

/// A pixel sample's position in its sequence (`Sampler::save` / `Sampler::restore`), without the sampler's
/// settings and caches.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct SampleState {
    pixel_key: u64,
    sample_key: u64,
    sample_index: u32,
    dim: u32,
}

/// Dimensions whose `ldsampler` seeds are cached per pixel.
const LD_CACHED: usize = 64;

impl Sampler {
    pub fn new(kind: SamplerKind, sample_count: u32) -> Sampler {
        let mut s = Sampler {
            kind,
            sample_count: 1,
            res: [1, 1],
            seed: 0,
            pixel_key: 0,
            sample_key: 0,
            sample_index: 0,
            dim: 0,
            ld_seeds: [ldsampler::DimSeeds::default(); LD_CACHED],
            ld_cached: 0,
            ld_cache_key: 0,
            ld_shuffle: ldsampler::shuffle(1),
        };
        s.set_sample_count(sample_count);
        s.start_pixel_sample([0, 0], 0);
        s
    }

    /// `<sampler type="...">` with `sample_count` (default 4), `seed` (default 0) and, for
    /// stratified and multijitter, `jitter` (default true).
    pub fn from_node(node: &Node) -> Result<Sampler> {
        if node.tag != "sampler" {
            return Err(Error::at(&node.loc, format!("expected a <sampler>, found <{}>", node.tag)));
        }
        let kind = match node.plugin.as_str() {
            "independent" => SamplerKind::Independent,
            "stratified" => SamplerKind::Stratified { jitter: node.boolean("jitter", true)? },
            "multijitter" => SamplerKind::MultiJitter { jitter: node.boolean("jitter", true)? },
            "ldsampler" => {
                // Mitsuba 0.x's ldsampler took the number of dimensions to precompute; padded
                // (0,2)-sequences cover every dimension, so it has no effect here.
                if let Some(d) = node.integer_opt("dimension")? {
                    if d < 1 {
                        return Err(Error::at(&node.loc, format!("ldsampler: dimension must be ≥ 1, got {}", d)));
                    }
                }
                SamplerKind::LowDiscrepancy
            }
            "paddedsobol" => SamplerKind::PaddedSobol,
            _ => return Err(crate::scene::unsupported(node, SUPPORTED)),
        };
        let count = node.integer("sample_count", 4)?;
        if !(1..=(1 << 24)).contains(&count) {
            let loc = node.get("sample_count").map(|p| p.loc.clone()).unwrap_or_else(|| node.loc.clone());
            return Err(Error::at(
                &loc,
                format!("{}: sample_count must be in [1, 2^24], got {}", node.describe(), count),
            ));
        }
        let seed = node.integer("seed", 0)?;
        let params: &[&str] = match kind {
            SamplerKind::Stratified { .. } | SamplerKind::MultiJitter { .. } => &["sample_count", "seed", "jitter"],
            SamplerKind::LowDiscrepancy => &["sample_count", "seed", "dimension"],
            _ => &["sample_count", "seed"],
        };
        node.check_all_used(params)?;
        let count = match kind {
            SamplerKind::LowDiscrepancy => ldsampler::scene_sample_count(count as u32),
            _ => count as u32,
        };
        let mut s = Sampler::new(kind, count);
        s.set_seed(seed as u64);
        Ok(s)
    }

    pub fn kind(&self) -> SamplerKind {
        self.kind
    }

    pub fn sample_count(&self) -> u32 {
        self.sample_count
    }

    /// Sets the samples per pixel (clamped to [1, 2^24]), rounded up: stratified to a square and
    /// multijitter to a near-square grid as Mitsuba 3 does (paddedsobol keeps it); ldsampler to a power of two, the
    /// smallest full (0,2)-net (covtrace renders the requested count, unlike Mitsuba; the XML
    /// count is rounded as Mitsuba's, to a power of four: `ldsampler::scene_sample_count`).
    pub fn set_sample_count(&mut self, n: u32) {
        let n = n.clamp(1, 1 << 24);
        self.res = match self.kind {
            SamplerKind::Independent => [n, 1],
            SamplerKind::Stratified { .. } => stratified::grid(n),
            SamplerKind::MultiJitter { .. } => multijitter::grid(n),
            SamplerKind::LowDiscrepancy => [n.next_power_of_two(), 1],
            SamplerKind::PaddedSobol => [n, 1],
        };
        self.sample_count = self.res[0] * self.res[1];
        if self.kind == SamplerKind::LowDiscrepancy {
            self.ld_shuffle = ldsampler::shuffle(self.sample_count);
        }
    }

    pub fn seed(&self) -> u64 {
        self.seed
    }

    /// Takes effect from the next `start_pixel_sample`.
    pub fn set_seed(&mut self, seed: u64) {
        self.seed = seed;
    }

    /// Begin sample `sample_index` of `pixel`; the dimension counter restarts at 0.
    /// Indices past `sample_count` start further independent rounds of the pattern.
    #[inline]
    pub fn start_pixel_sample(&mut self, pixel: [u32; 2], sample_index: u32) {
        self.pixel_key = hash::pixel_key(self.seed, pixel);
        self.sample_index = sample_index;
        self.dim = 0;
        match self.kind {
            SamplerKind::Independent => self.sample_key = independent::sample_key(self.pixel_key, sample_index),
            SamplerKind::LowDiscrepancy | SamplerKind::PaddedSobol => {
                if self.ld_cache_key != self.pixel_key {
                    self.ld_cache_key = self.pixel_key;
                    self.ld_cached = 0;
                }
            }
            _ => {}
        }
    }

    /// Where the current pixel sample stands (its keys and the next dimension), to draw its later values
    /// after other samples were drawn with this sampler (batched integrators keep one per path).
    #[inline]
    pub fn save(&self) -> SampleState {
        SampleState { pixel_key: self.pixel_key, sample_key: self.sample_key, sample_index: self.sample_index, dim: self.dim }
    }

    /// Continue the pixel sample `state` was saved from: the next values are the ones it would have drawn.
    #[inline]
    pub fn restore(&mut self, state: SampleState) {
        self.pixel_key = state.pixel_key;
        self.sample_key = state.sample_key;
        self.sample_index = state.sample_index;
        self.dim = state.dim;
        if matches!(self.kind, SamplerKind::LowDiscrepancy | SamplerKind::PaddedSobol) && self.ld_cache_key != state.pixel_key {
            self.ld_cache_key = state.pixel_key;
            self.ld_cached = 0;
        }
    }

    /// `ldsampler::dim_seeds(pixel_key, d)`, from the per-pixel cache where it can.
    #[inline(always)]
    fn ld_dim_seeds(&mut self, d: u32) -> ldsampler::DimSeeds {
        if (d as usize) < LD_CACHED {
            let bit = 1u64 << d;
            if self.ld_cached & bit == 0 {
                self.ld_seeds[d as usize] = ldsampler::dim_seeds(self.pixel_key, d);
                self.ld_cached |= bit;
            }
            self.ld_seeds[d as usize]
        } else {
            ldsampler::dim_seeds(self.pixel_key, d)
        }
    }

    /// The dimension the next `next_1d`/`next_2d` call will use.
    pub fn dimension(&self) -> u32 {
        self.dim
    }

    /// The next value; `independent`, `ldsampler` and `paddedsobol` inline, the grid samplers out of line.
    #[inline(always)]
    pub fn next_1d(&mut self) -> f32 {
        let d = self.dim;
        self.dim += 1;
        let v = match self.kind {
            SamplerKind::Independent => independent::sample_1d(self.sample_key, d),
            SamplerKind::LowDiscrepancy => {
                let seeds = self.ld_dim_seeds(d);
                ldsampler::sample_1d_seeded(seeds, self.sample_index, self.ld_shuffle)
            }
            SamplerKind::PaddedSobol => paddedsobol::sample_1d_seeded(self.ld_dim_seeds(d), self.sample_index),
            _ => self.grid_1d(d),
        };
        v.min(ONE_MINUS_EPSILON)
    }

    #[inline(always)]
    pub fn next_2d(&mut self) -> Vec2 {
        let d = self.dim;
        self.dim += 1;
        let [x, y] = match self.kind {
            SamplerKind::Independent => independent::sample_2d(self.sample_key, d),
            SamplerKind::LowDiscrepancy => {
                let seeds = self.ld_dim_seeds(d);
                ldsampler::sample_2d_seeded(seeds, self.sample_index, self.ld_shuffle)
            }
            SamplerKind::PaddedSobol => paddedsobol::sample_2d_seeded(self.ld_dim_seeds(d), self.sample_index),
            _ => self.grid_2d(d),
        };
        vec2(x.min(ONE_MINUS_EPSILON), y.min(ONE_MINUS_EPSILON))
    }

    /// `stratified` and `multijitter` values of dimension `d`.
    #[inline(never)]
    fn grid_1d(&self, d: u32) -> f32 {
        match self.kind {
            SamplerKind::Stratified { jitter } | SamplerKind::MultiJitter { jitter } => {
                stratified::sample_1d(self.pixel_key, self.sample_index, d, self.sample_count, jitter)
            }
            _ => unreachable!("grid_1d: {:?}", self.kind),
        }
    }

    #[inline(never)]
    fn grid_2d(&self, d: u32) -> [f32; 2] {
        match self.kind {
            SamplerKind::Stratified { jitter } => stratified::sample_2d(self.pixel_key, self.sample_index, d, self.res[0], jitter),
            SamplerKind::MultiJitter { jitter } => multijitter::sample_2d(self.pixel_key, self.sample_index, d, self.res, jitter),
            _ => unreachable!("grid_2d: {:?}", self.kind),
        }
    }
}

#[cfg(test)]
mod tests;
