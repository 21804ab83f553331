//! Reconstruction filters (XML tag `rfilter`), one file per type. Each is separable: the 2D
//! weight of a sample at offset (dx, dy) from a pixel centre is `eval(dx) * eval(dy)`.
#[path = "box.rs"]
pub mod box_filter;
pub mod gaussian;
pub mod mitchell;
pub mod tent;

use crate::error::{Error, Result};
use crate::scene::props::Node;

pub const SUPPORTED: &[&str] = &["box", "tent", "gaussian", "mitchell"];

#[derive(Clone, Copy, Debug, PartialEq)]
pub enum RFilter {
    Box { radius: f32 },
    Tent { radius: f32 },
    Gaussian { stddev: f32, radius: f32 },
    Mitchell { b: f32, c: f32, radius: f32 },
}

impl Default for RFilter {
    /// Mitsuba's default: a Gaussian of standard deviation 0.5.
    fn default() -> RFilter {
        gaussian::new(0.5)
    }
}

impl RFilter {
    pub fn from_node(node: &Node) -> Result<RFilter> {
        if node.tag != "rfilter" {
            return Err(Error::at(&node.loc, format!("expected an <rfilter>, found <{}>", node.tag)));
        }
        let f = match node.plugin.as_str() {
            "box" => box_filter::from_node(node)?,
            "tent" => tent::from_node(node)?,
            "gaussian" => gaussian::from_node(node)?,
            "mitchell" => mitchell::from_node(node)?,
            other => {
                return Err(Error::at(
                    &node.loc,
                    format!("unsupported rfilter type '{}'; supported: {}", other, SUPPORTED.join(", ")),
                ))
            }
        };
        Ok(f)
    }

    /// Half-width of the support, in pixels.
    #[inline]
    pub fn radius(&self) -> f32 {
        match *self {
            RFilter::Box { radius } | RFilter::Tent { radius } => radius,
            RFilter::Gaussian { radius, .. } | RFilter::Mitchell { radius, .. } => radius,
        }
    }

    /// The 1D filter at offset `x` (unnormalised, as Mitsuba defines it; zero outside the radius).
    #[inline]
    pub fn eval(&self, x: f32) -> f32 {
        match *self {
            RFilter::Box { radius } => box_filter::eval(x, radius),
            RFilter::Tent { radius } => tent::eval(x, radius),
            RFilter::Gaussian { stddev, radius } => gaussian::eval(x, stddev, radius),
            RFilter::Mitchell { b, c, radius } => mitchell::eval(x, b, c, radius),
        }
    }

    /// Integral of `eval` over its support (composite Simpson rule on 4096 intervals, exact
    /// for the piecewise polynomials up to the kinks, < 1e-6 relative error otherwise).
    pub fn integral(&self) -> f64 {
        let r = self.radius() as f64;
        match *self {
            RFilter::Box { radius } => 2.0 * radius as f64,
            _ => {
                let n = 4096;
                let h = 2.0 * r / n as f64;
                let mut s = 0.0;
                for i in 0..=n {
                    let w = if i == 0 || i == n {
                        1.0
                    } else if i % 2 == 1 {
                        4.0
                    } else {
                        2.0
                    };
                    s += w * self.eval((-r + i as f64 * h) as f32) as f64;
                }
                s * h / 3.0
            }
        }
    }
}

/// A filter's 1D weights tabulated on [0, radius] at `TABLE_CELLS` intervals, evaluated by linear
/// interpolation (the filters are even functions): one multiply-add instead of an `exp` or a cubic
/// per tap. Interpolation error ≤ h²/8 · max|f''| with h = radius / TABLE_CELLS: for the Gaussian
/// (f'' ≤ 1/σ², h = 4σ/2048) below 5e-7 of its peak; tent kinks fall on nodes (exact). For the
/// continuous filters only (tent, Gaussian, Mitchell: zero at the radius); not for box steps.
#[derive(Debug)]
pub struct WeightTable {
    /// TABLE_CELLS + 2 values: the nodes, then a zero so `i + 1` is always in bounds.
    values: Box<[f32; TABLE_CELLS + 2]>,
    /// Cells per pixel of offset.
    scale: f32,
}

pub const TABLE_CELLS: usize = 2048;

impl WeightTable {
    pub fn new(f: &RFilter) -> WeightTable {
        let r = f.radius();
        let h = r as f64 / TABLE_CELLS as f64;
        let mut values: Vec<f32> = (0..=TABLE_CELLS).map(|i| f.eval((i as f64 * h) as f32)).collect();
        values.push(0.0);
        let values: Box<[f32; TABLE_CELLS + 2]> = match values.into_boxed_slice().try_into() {
            Ok(v) => v,
            Err(_) => unreachable!("TABLE_CELLS + 2 values were pushed"),
        };
        WeightTable { values, scale: (TABLE_CELLS as f64 / r as f64) as f32 }
    }

    /// The filter at offset `x` (zero at and beyond the radius).
    #[inline(always)]
    pub fn eval(&self, x: f32) -> f32 {
        let t = x.abs() * self.scale;
        // `as usize` saturates (NaN → 0); offsets at or past the radius give zero.
        let i = t as usize;
        if i >= TABLE_CELLS {
            return 0.0;
        }
        let a = self.values[i];
        let b = self.values[i + 1];
        a + (b - a) * (t - i as f32)
    }

    /// `eval` at four finite offsets at once (SSE on x86_64: the same operations lane by lane, no
    /// fused multiply-add, so the same values bit for bit).
    #[inline(always)]
    pub fn eval4(&self, x: [f32; 4]) -> [f32; 4] {
        #[cfg(target_arch = "x86_64")]
        {
            use std::arch::x86_64::*;
            // SAFETY: SSE2 is part of the x86_64 baseline; the gathers below index a fixed-size array
            // with indices checked against TABLE_CELLS.
            unsafe {
                let t = _mm_mul_ps(_mm_andnot_ps(_mm_set1_ps(-0.0), _mm_loadu_ps(x.as_ptr())), _mm_set1_ps(self.scale));
                // t ≥ 0: below TABLE_CELLS exactly when its truncation is (out-of-range lanes give 0).
                let inside = _mm_cmplt_ps(t, _mm_set1_ps(TABLE_CELLS as f32));
                let i = _mm_and_si128(_mm_cvttps_epi32(t), _mm_castps_si128(inside));
                let mut idx = [0i32; 4];
                _mm_storeu_si128(idx.as_mut_ptr() as *mut __m128i, i);
                let idx = idx.map(|k| (k as usize).min(TABLE_CELLS - 1));
                let a = _mm_setr_ps(self.values[idx[0]], self.values[idx[1]], self.values[idx[2]], self.values[idx[3]]);
                let b = _mm_setr_ps(
                    self.values[idx[0] + 1],
                    self.values[idx[1] + 1],
                    self.values[idx[2] + 1],
                    self.values[idx[3] + 1],
                );
                let w = _mm_add_ps(a, _mm_mul_ps(_mm_sub_ps(b, a), _mm_sub_ps(t, _mm_cvtepi32_ps(i))));
                let mut out = [0.0f32; 4];
                _mm_storeu_ps(out.as_mut_ptr(), _mm_and_ps(w, inside));
                out
            }
        }
        #[cfg(not(target_arch = "x86_64"))]
        x.map(|v| self.eval(v))
    }

    /// The shared table of `f` (built once per distinct filter in the process).
    pub fn shared(f: &RFilter) -> std::sync::Arc<WeightTable> {
        static CACHE: std::sync::Mutex<Vec<(RFilter, std::sync::Arc<WeightTable>)>> = std::sync::Mutex::new(Vec::new());
        let mut c = CACHE.lock().unwrap_or_else(|e| e.into_inner());
        if let Some((_, t)) = c.iter().find(|(g, _)| g == f) {
            return t.clone();
        }
        let t = std::sync::Arc::new(WeightTable::new(f));
        c.push((*f, t.clone()));
        t
    }
}

/// Reads the `radius` parameter, checking it is positive and at most 16 pixels.
pub(crate) fn radius_param(node: &Node, name: &str, default: f64) -> Result<f32> {
    let v = node.float(name, default)?;
    if !(v > 0.0 && v <= 16.0) {
        let loc = node.get(name).map(|p| p.loc.clone()).unwrap_or_else(|| node.loc.clone());
        return Err(Error::at(&loc, format!("{}: '{}' must be in (0, 16] pixels, got {}", node.describe(), name, v)));
    }
    Ok(v as f32)
}

#[cfg(test)]
mod weight_table_tests {
    use super::*;

    /// `eval4` gives `eval`'s values bit for bit, inside the radius, at it, beyond it and on both sides.
    #[test]
    fn eval4_equals_eval_bit_for_bit() {
        for f in [
            RFilter::Gaussian { stddev: 0.5, radius: 2.0 },
            RFilter::Tent { radius: 1.0 },
            RFilter::Mitchell { b: 1.0 / 3.0, c: 1.0 / 3.0, radius: 2.0 },
        ] {
            let tab = WeightTable::new(&f);
            let r = f.radius();
            for k in 0..4001 {
                let x0 = -1.25 * r + k as f32 * (2.5 * r / 4000.0);
                let xs = [x0, -x0, x0 * 0.37 + 0.01, r * (1.0 + k as f32)];
                let w4 = tab.eval4(xs);
                for l in 0..4 {
                    assert_eq!(w4[l].to_bits(), tab.eval(xs[l]).to_bits(), "{f:?} at {}", xs[l]);
                }
            }
            assert_eq!(tab.eval4([r, -r, 0.0, 1e30]).map(f32::to_bits), [r, -r, 0.0, 1e30].map(|x| tab.eval(x).to_bits()));
        }
    }
}
