//! Voxel traversal of a segment (Amanatides & Woo 1987, "A fast voxel traversal algorithm for ray
//! tracing"): the voxels a segment passes through, in order, each with the parameter interval spent in it.
use crate::frequency::covariance::Vec3d;

/// A regular grid of cubic voxels: voxel `(i, j, k)` spans `origin + [i, i+1)·h` (and likewise in y, z).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct GridGeom {
    pub origin: Vec3d,
    /// Voxel edge length (scene units).
    pub h: f64,
    pub dims: [u32; 3],
}

impl GridGeom {
    pub fn voxel_count(&self) -> usize {
        self.dims.iter().map(|&d| d as usize).product()
    }
    /// The voxel containing `p`, or None outside the grid.
    #[inline]
    pub fn voxel_of(&self, p: Vec3d) -> Option<[u32; 3]> {
        let mut c = [0u32; 3];
        for a in 0..3 {
            // floor(f) ∈ [0, dims) ⟺ f ∈ [0, dims), where truncation is the floor (no libm call).
            let f = (p[a] - self.origin[a]) / self.h;
            if !(f >= 0.0 && f < self.dims[a] as f64) {
                return None;
            }
            c[a] = f as u32;
        }
        Some(c)
    }
    #[inline]
    pub fn center(&self, c: [u32; 3]) -> Vec3d {
        [0, 1, 2].map(|a| self.origin[a] + (c[a] as f64 + 0.5) * self.h)
    }
    /// The grid's far corner.
    pub fn max_corner(&self) -> Vec3d {
        [0, 1, 2].map(|a| self.origin[a] + self.dims[a] as f64 * self.h)
    }
    /// The part `[s0, s1] ∩ [lo, hi]` of the line `o + s·d` inside the grid box (slab test), if not empty.
    pub fn clip(&self, o: Vec3d, d: Vec3d, lo: f64, hi: f64) -> Option<(f64, f64)> {
        let (mut s0, mut s1) = (lo, hi);
        let top = self.max_corner();
        for a in 0..3 {
            if d[a] == 0.0 {
                if o[a] < self.origin[a] || o[a] >= top[a] {
                    return None;
                }
                continue;
            }
            let inv = 1.0 / d[a];
            let (mut ta, mut tb) = ((self.origin[a] - o[a]) * inv, (top[a] - o[a]) * inv);
            if ta > tb {
                std::mem::swap(&mut ta, &mut tb);
            }
            s0 = s0.max(ta);
            s1 = s1.min(tb);
        }
        if s0 < s1 { Some((s0, s1)) } else { None }
    }
}

/// One step of a traversal: the voxel and the parameter interval `[enter, exit]` of the segment inside it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DdaStep {
    pub voxel: [u32; 3],
    pub enter: f64,
    pub exit: f64,
}

/// Iterator over the voxels of `o + s·d`, `s ∈ [s0, s1]`, in order of increasing `s`. Intervals are
/// contiguous and of positive length (a pass exactly through an edge or corner yields no empty step).
#[derive(Clone, Debug)]
pub struct Dda {
    geom: GridGeom,
    o: Vec3d,
    d: Vec3d,
    cell: [i64; 3],
    step: [i64; 3],
    /// Parameters of the current cell's next face on each axis (only the crossed axis changes per step).
    t: [f64; 3],
    s: f64,
    end: f64,
}

impl Dda {
    pub fn new(geom: &GridGeom, o: Vec3d, d: Vec3d, s0: f64, s1: f64) -> Dda {
        let mut dda = Dda { geom: *geom, o, d, cell: [0; 3], step: [0; 3], t: [f64::INFINITY; 3], s: 0.0, end: -1.0 };
        let Some((a, b)) = geom.clip(o, d, s0, s1) else {
            return dda;
        };
        dda.s = a;
        dda.end = b;
        // The voxel at the interval's midpoint side of the entry: robust when the entry lies on a face.
        let probe = a + (b - a).min(geom.h) * 1e-9;
        for k in 0..3 {
            // Truncation differs from the floor only below 0, where both clamp to 0.
            let x = ((o[k] + probe * d[k] - geom.origin[k]) / geom.h) as i64;
            dda.cell[k] = x.clamp(0, geom.dims[k] as i64 - 1);
            dda.step[k] = if d[k] > 0.0 {
                1
            } else if d[k] < 0.0 {
                -1
            } else {
                0
            };
        }
        dda.t = [dda.boundary(0), dda.boundary(1), dda.boundary(2)];
        dda
    }

    /// Parameter at which the segment leaves the current cell through axis `k`'s next face.
    #[inline]
    fn boundary(&self, k: usize) -> f64 {
        self.boundary_of(k, self.cell[k])
    }

    /// Parameter at which the segment leaves cell `cell` (along axis `k`) through its next face.
    #[inline]
    fn boundary_of(&self, k: usize, cell: i64) -> f64 {
        if self.step[k] == 0 {
            return f64::INFINITY;
        }
        let face = cell + if self.step[k] > 0 { 1 } else { 0 };
        (self.geom.origin[k] + face as f64 * self.geom.h - self.o[k]) / self.d[k]
    }

    /// Skips the rest of the block of `size³` voxels `block` (voxel `c` is in block `c / size`) when the
    /// traversal is still inside it: afterwards the iterator continues exactly as if every remaining voxel
    /// of the block had been stepped over (same later steps, bit for bit). For a march over blocks known
    /// empty. [`Dda::skip_box`] of the block's voxels (clipped to the grid).
    pub fn skip_block(&mut self, block: [u32; 3], size: u32) {
        let lo = block.map(|b| b * size);
        let hi = [0, 1, 2].map(|k| ((block[k] + 1) * size - 1).min(self.geom.dims[k] - 1));
        self.skip_box(lo, hi);
    }

    /// Skips the rest of the box of voxels `lo..=hi` (per axis, inside the grid) when the traversal's
    /// current cell is in it: afterwards the iterator continues exactly as if every remaining voxel of the
    /// box had been stepped over (same later steps, bit for bit). For a march over boxes known empty.
    ///
    /// Why exact: the traversal leaves the box when it crosses the first of the box's exit faces, at
    /// `s_exit` (the same face formula as the steps). Until then every step is inside the box; at `s_exit`
    /// the stepping crosses every face whose parameter is `≤ s_exit` on every axis (ties cross as empty
    /// steps, which yield nothing) before its next step of positive length. So the state after the box is
    /// each axis advanced past its faces `≤ s_exit`, with `s = s_exit`; a cell leaving the grid (or
    /// `s_exit` past the end) ends the traversal, as stepping would. The face parameters grow along the
    /// direction of travel (the face formula is monotone in the face index, rounding included), so the
    /// first face `> s_exit` is found from the cell of the exit point, corrected by the face formula.
    pub fn skip_box(&mut self, lo: [u32; 3], hi: [u32; 3]) {
        if !(self.s < self.end) {
            return;
        }
        if (0..3).any(|k| self.cell[k] < lo[k] as i64 || self.cell[k] > hi[k] as i64) {
            return;
        }
        self.leave_box([0, 1, 2].map(|k| if self.step[k] > 0 { hi[k] as i64 } else { lo[k] as i64 }));
    }

    /// [`Dda::skip_box`] of the box of the voxels up to `r − 1` ahead of `voxel` along each axis, in the direction of
    /// travel (the + side on an axis the segment does not move along), clipped to the grid, after the step out of
    /// `voxel` (as [`Dda::march_ahead`] calls it): the same state after it, bit for bit, without forming the box. That
    /// box holds the current cell (one step from `voxel`, `r ≥ 2`) unless the step left the grid, which ended the
    /// traversal; `r < 2` skips nothing (the box is `voxel` alone).
    pub fn skip_ahead(&mut self, voxel: [u32; 3], r: u32) {
        if !(self.s < self.end) || r < 2 {
            return;
        }
        let dims = self.geom.dims;
        self.leave_box([0, 1, 2].map(|k| {
            if self.step[k] > 0 {
                (voxel[k] + (r - 1)).min(dims[k] - 1) as i64
            } else {
                voxel[k].saturating_sub(r - 1) as i64
            }
        }));
    }

    /// The rest of [`Dda::skip_box`] once the current cell is known to lie in the box: `last[k]`, the box's last cell
    /// along the travel on each axis the segment moves along (ignored on the others).
    #[inline(always)]
    fn leave_box(&mut self, last: [i64; 3]) {
        // The exit face and the axis (and box cell) it belongs to, the first on ties.
        let (mut s_exit, mut exit_axis, mut exit_cell) = (f64::INFINITY, 3, 0);
        for k in 0..3 {
            if self.step[k] == 0 {
                continue;
            }
            let last = last[k];
            let b = self.boundary_of(k, last);
            if b < s_exit {
                (s_exit, exit_axis, exit_cell) = (b, k, last);
            }
        }
        if !(s_exit < self.end) {
            self.end = self.s;
            return;
        }
        for k in 0..3 {
            let st = self.step[k];
            if st == 0 || self.t[k] > s_exit {
                continue;
            }
            // First cell (along the travel, after the current one) whose next face lies beyond `s_exit`:
            // on the exit axis the cell after the box's last (whose face is `s_exit`, so every cell up to it has
            // its face at or before `s_exit`); else start from the cell of the exit point, then correct by the exact
            // face formula. Truncation is the floor for x ≥ 0; below (or NaN) any cell before the grid is as good a start.
            let mut c = if k == exit_axis {
                exit_cell + st
            } else {
                let x = (self.o[k] + s_exit * self.d[k] - self.geom.origin[k]) / self.geom.h;
                if x >= 0.0 { (x as i64).min(self.geom.dims[k] as i64) } else { -1 }
            };
            if (c - self.cell[k]) * st < 1 {
                c = self.cell[k] + st;
            }
            // `b`: the face parameter of cell `c` (each face computed once; the last is the new `t`).
            let mut b = self.boundary_of(k, c);
            if b <= s_exit {
                while b <= s_exit {
                    c += st;
                    b = self.boundary_of(k, c);
                }
            } else if k != exit_axis {
                // Only when no face was crossed forward: the cell before may already lie beyond `s_exit`.
                while (c - st - self.cell[k]) * st >= 1 {
                    let before = self.boundary_of(k, c - st);
                    if !(before > s_exit) {
                        break;
                    }
                    c -= st;
                    b = before;
                }
            }
            if c < 0 || c >= self.geom.dims[k] as i64 {
                self.end = self.s;
                return;
            }
            self.cell[k] = c;
            self.t[k] = b;
        }
        self.s = s_exit;
    }
}

/// The axis whose face parameter is smallest (the first on ties, x before y before z): the face a step leaves by.
#[inline(always)]
fn nearest_face(t: [f64; 3]) -> usize {
    if t[0] <= t[1] && t[0] <= t[2] {
        0
    } else if t[1] <= t[2] {
        1
    } else {
        2
    }
}

impl Dda {
    /// The next step's voxel: the same sequence as [`Iterator::next`] (steps of positive length only), for
    /// marches that do not need the parameter interval. The parameters are never NaN (finite origin and
    /// direction, `d[k] ≠ 0` wherever a face parameter is computed), so plain comparisons choose exactly
    /// what `min`/`max` choose.
    #[inline]
    pub fn next_voxel(&mut self) -> Option<[u32; 3]> {
        loop {
            if !(self.s < self.end) {
                return None;
            }
            let t = self.t;
            let k = nearest_face(t);
            let voxel = [self.cell[0] as u32, self.cell[1] as u32, self.cell[2] as u32];
            let enter = self.s;
            let exit;
            if t[k] < self.end {
                exit = t[k];
                self.cell[k] += self.step[k];
                if self.cell[k] < 0 || self.cell[k] >= self.geom.dims[k] as i64 {
                    self.end = if exit > enter { exit } else { enter };
                } else {
                    self.t[k] = self.boundary(k);
                }
            } else {
                exit = self.end;
                self.end = if exit > enter { exit } else { enter };
            }
            self.s = if exit > enter { exit } else { enter };
            if exit > enter {
                return Some(voxel);
            }
        }
    }
}

impl Dda {
    /// Runs the rest of the traversal, calling `visit` with each voxel of [`Dda::next_voxel`]'s sequence;
    /// when `visit` returns true the rest of that voxel's block of `size³` voxels is skipped
    /// ([`Dda::skip_block`]). The same voxels, in the same order, as the loop over `next_voxel` with those
    /// skips (the same face parameters, bit for bit).
    #[inline]
    pub fn march(&mut self, size: u32, mut visit: impl FnMut([u32; 3]) -> bool) {
        let dims = self.geom.dims;
        self.march_boxes(|v, _| {
            visit(v).then(|| (v.map(|x| x / size * size), [0, 1, 2].map(|k| ((v[k] / size + 1) * size - 1).min(dims[k] - 1))))
        });
    }

    /// Runs the rest of the traversal, calling `visit` with each voxel of [`Dda::next_voxel`]'s sequence and
    /// its linear index `x + nx·(y + ny·z)`; when `visit` returns a box `(lo, hi)` holding that voxel, the rest
    /// of the box is skipped ([`Dda::skip_box`]). The same voxels, in the same order, as the loop over
    /// `next_voxel` with those skips (the same face parameters, bit for bit); each axis' state is kept in its
    /// own variables so the step stays in registers, and the index follows the steps.
    #[inline]
    pub fn march_boxes(&mut self, visit: impl FnMut([u32; 3], usize) -> Option<([u32; 3], [u32; 3])>) {
        self.march_skipping(visit, |dda, _, (lo, hi)| dda.skip_box(lo, hi));
    }

    /// [`Dda::march_boxes`] whose visitor returns `r` for the box of the voxels up to `r − 1` ahead of the visited one
    /// ([`Dda::skip_ahead`]; 0: no skip): the same voxels and face parameters as returning that box.
    #[inline]
    pub fn march_ahead(&mut self, mut visit: impl FnMut([u32; 3], usize) -> u32) {
        self.march_skipping(
            |v, i| match visit(v, i) {
                0 => None,
                r => Some(r),
            },
            |dda, v, r| dda.skip_ahead(v, r),
        );
    }

    /// The loop of [`Dda::march_boxes`]: `skip(self, voxel, what)` for each visited voxel whose `visit` returns `what`.
    #[inline(always)]
    fn march_skipping<W>(&mut self, mut visit: impl FnMut([u32; 3], usize) -> Option<W>, skip: impl Fn(&mut Dda, [u32; 3], W)) {
        let (o, d, h) = (self.o, self.d, self.geom.h);
        let origin = self.geom.origin;
        let dims = self.geom.dims.map(|x| x as i64);
        let (s0, s1, s2) = (self.step[0], self.step[1], self.step[2]);
        let (f0, f1, f2) = ((s0 > 0) as i64, (s1 > 0) as i64, (s2 > 0) as i64);
        // The index's change per step along each axis.
        let (i0, i1, i2) = (s0, s1 * dims[0], s2 * dims[0] * dims[1]);
        'outer: loop {
            let [mut c0, mut c1, mut c2] = self.cell;
            let [mut t0, mut t1, mut t2] = self.t;
            let (mut s, mut end) = (self.s, self.end);
            let mut index = c0 + dims[0] * (c1 + dims[1] * c2);
            macro_rules! axis {
                ($k:expr, $t:ident, $c:ident, $st:ident, $f:ident, $di:ident, $enter:ident) => {{
                    if $t < end {
                        let exit = $t;
                        $c += $st;
                        index += $di;
                        if $c < 0 || $c >= dims[$k] {
                            end = if exit > $enter { exit } else { $enter };
                        } else {
                            $t = (origin[$k] + ($c + $f) as f64 * h - o[$k]) / d[$k];
                        }
                        exit
                    } else {
                        let exit = end;
                        end = if exit > $enter { exit } else { $enter };
                        exit
                    }
                }};
            }
            while s < end {
                let voxel = [c0 as u32, c1 as u32, c2 as u32];
                let here = index as usize;
                let enter = s;
                let exit = if t0 <= t1 && t0 <= t2 {
                    axis!(0, t0, c0, s0, f0, i0, enter)
                } else if t1 <= t2 {
                    axis!(1, t1, c1, s1, f1, i1, enter)
                } else {
                    axis!(2, t2, c2, s2, f2, i2, enter)
                };
                s = if exit > enter { exit } else { enter };
                if exit > enter {
                    if let Some(what) = visit(voxel, here) {
                        (self.cell, self.t, self.s, self.end) = ([c0, c1, c2], [t0, t1, t2], s, end);
                        skip(self, voxel, what);
                        continue 'outer;
                    }
                }
            }
            (self.cell, self.t, self.s, self.end) = ([c0, c1, c2], [t0, t1, t2], s, end);
            return;
        }
    }
}

impl Iterator for Dda {
    type Item = DdaStep;
    #[inline]
    fn next(&mut self) -> Option<DdaStep> {
        loop {
            if !(self.s < self.end) {
                return None;
            }
            let t = self.t;
            let k = nearest_face(t);
            let exit = t[k].min(self.end);
            let voxel = [self.cell[0] as u32, self.cell[1] as u32, self.cell[2] as u32];
            let enter = self.s;
            self.s = exit.max(enter);
            if t[k] < self.end {
                self.cell[k] += self.step[k];
                if self.cell[k] < 0 || self.cell[k] >= self.geom.dims[k] as i64 {
                    self.end = self.s;
                } else {
                    self.t[k] = self.boundary(k);
                }
            } else {
                self.end = self.s;
            }
            if exit > enter {
                return Some(DdaStep { voxel, enter, exit });
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::samplers::hash::{mix64, to_unit};

    fn rnd(k: &mut u64) -> f64 {
        *k = k.wrapping_add(1);
        to_unit(mix64(*k) as u32) as f64
    }

    /// Random segments (inside, crossing and missing a non-cubic grid, some axis-aligned): the DDA's steps
    /// are contiguous, cover exactly the clipped segment, each step's midpoint lies in its voxel, and the
    /// set of voxels equals the set found by brute force (the voxel of each of 20000 points spread along
    /// the segment), apart from voxels crossed for less than the brute-force spacing, which must then lie
    /// next to a neighbouring step.
    #[test]
    fn dda_visits_the_voxels_of_a_sampled_segment() {
        let geom = GridGeom { origin: [-1.0, 0.5, 2.0], h: 0.25, dims: [7, 5, 9] };
        let mut k = 12345u64;
        let mut visited_total = 0;
        for case in 0..300 {
            let (p, mut q) = segment_around(&geom, &mut k);
            if case % 10 == 0 {
                q[1] = p[1]; // parallel to a plane
            }
            if case % 20 == 0 {
                q[2] = p[2]; // parallel to an axis
            }
            let diff = [q[0] - p[0], q[1] - p[1], q[2] - p[2]];
            let len = (diff[0] * diff[0] + diff[1] * diff[1] + diff[2] * diff[2]).sqrt();
            let d = diff.map(|x| x / len);
            let steps: Vec<DdaStep> = Dda::new(&geom, p, d, 0.0, len).collect();
            let clip = geom.clip(p, d, 0.0, len);
            match clip {
                None => assert!(steps.is_empty(), "case {case}: steps outside the grid"),
                Some((a, b)) => {
                    assert!(!steps.is_empty(), "case {case}");
                    assert!((steps[0].enter - a).abs() < 1e-12 && (steps[steps.len() - 1].exit - b).abs() < 1e-12);
                    for w in steps.windows(2) {
                        assert_eq!(w[0].exit, w[1].enter, "case {case}: gap");
                        let dist: u32 = (0..3).map(|i| w[0].voxel[i].abs_diff(w[1].voxel[i])).sum();
                        assert_eq!(dist, 1, "case {case}: consecutive voxels must share a face");
                    }
                    for s in &steps {
                        let m = (s.enter + s.exit) / 2.0;
                        let pm = [0, 1, 2].map(|i| p[i] + m * d[i]);
                        assert_eq!(geom.voxel_of(pm), Some(s.voxel), "case {case}: midpoint outside its voxel");
                    }
                    let n = 20000;
                    let spacing = len / n as f64;
                    let mut brute = std::collections::BTreeSet::new();
                    for i in 0..n {
                        let s = (i as f64 + 0.5) * spacing;
                        if let Some(v) = geom.voxel_of([0, 1, 2].map(|j| p[j] + s * d[j])) {
                            brute.insert(v);
                            let st = steps.iter().find(|st| st.voxel == v).expect("sampled voxel not visited");
                            assert!(s >= st.enter - 1e-9 && s <= st.exit + 1e-9, "case {case}: sample outside its step");
                        }
                    }
                    for s in &steps {
                        if s.exit - s.enter > 2.0 * spacing {
                            assert!(brute.contains(&s.voxel), "case {case}: visited voxel not on the segment");
                        }
                    }
                    visited_total += steps.len();
                }
            }
        }
        assert!(visited_total > 1000, "the random segments must exercise the traversal ({visited_total})");
    }

    /// Ends drawn uniformly in the grid's box grown by 0.5 on every side (p and q per axis, in that order).
    fn segment_around(geom: &GridGeom, k: &mut u64) -> ([f64; 3], [f64; 3]) {
        let top = geom.max_corner();
        let (mut p, mut q) = ([0.0; 3], [0.0; 3]);
        for a in 0..3 {
            let (lo, hi) = (geom.origin[a] - 0.5, top[a] + 0.5);
            p[a] = lo + (hi - lo) * rnd(k);
            q[a] = lo + (hi - lo) * rnd(k);
        }
        (p, q)
    }

    /// Case `case` of the awkward segments the skip tests march: random around the grid; every 7th with its ends
    /// snapped to voxel faces, every 10th / 20th level in y / z, every 50th from a voxel corner (one of
    /// `corner_cells` per axis) `span` long per axis. Origin, unit direction and length; `None` for zero length.
    fn awkward_segment(
        geom: &GridGeom,
        k: &mut u64,
        case: usize,
        corner_cells: f64,
        span: f64,
    ) -> Option<([f64; 3], [f64; 3], f64)> {
        let (mut p, mut q) = segment_around(geom, k);
        if case % 7 == 0 {
            for a in 0..3 {
                p[a] = geom.origin[a] + ((p[a] - geom.origin[a]) / geom.h).round() * geom.h;
                q[a] = geom.origin[a] + ((q[a] - geom.origin[a]) / geom.h).round() * geom.h;
            }
        }
        if case % 10 == 0 {
            q[1] = p[1];
        }
        if case % 20 == 0 {
            q[2] = p[2];
        }
        if case % 50 == 0 {
            let c = [0, 1, 2].map(|a| geom.origin[a] + (rnd(k) * corner_cells).floor() * geom.h);
            p = c;
            q = [c[0] + span, c[1] + span * (case % 3) as f64 / 2.0, c[2] + span];
        }
        let diff = [q[0] - p[0], q[1] - p[1], q[2] - p[2]];
        let len = (diff[0] * diff[0] + diff[1] * diff[1] + diff[2] * diff[2]).sqrt();
        (len > 0.0).then(|| (p, diff.map(|x| x / len), len))
    }

    /// Skipping blocks marked empty leaves the steps in the other blocks bit-identical to stepping through
    /// every voxel: random segments (inside, crossing, along grid planes and axes, through corners), on a
    /// grid whose dimensions are not multiples of the block size, with a random half of the blocks empty.
    #[test]
    fn skipping_empty_blocks_keeps_the_other_steps_exactly() {
        let geom = GridGeom { origin: [-1.0, 0.5, 2.0], h: 0.25, dims: [11, 7, 13] };
        let size = 3u32;
        let mut k = 777u64;
        let empty: Vec<bool> = (0..4 * 3 * 5).map(|_| rnd(&mut k) < 0.5).collect();
        let is_empty = |v: [u32; 3]| empty[((v[2] / size) * 3 + v[1] / size) as usize * 4 + (v[0] / size) as usize];
        let (mut kept, mut skipped_total) = (0usize, 0usize);
        for case in 0..2000 {
            let Some((p, d, len)) = awkward_segment(&geom, &mut k, case, 6.0, 2.0) else { continue };
            let all: Vec<DdaStep> = Dda::new(&geom, p, d, 0.0, len).filter(|st| !is_empty(st.voxel)).collect();
            let mut fast = Vec::new();
            let mut dda = Dda::new(&geom, p, d, 0.0, len);
            while let Some(st) = dda.next() {
                if is_empty(st.voxel) {
                    skipped_total += 1;
                    dda.skip_block(st.voxel.map(|x| x / size), size);
                } else {
                    fast.push(st);
                }
            }
            assert_eq!(fast, all, "case {case}");
            // The same march by voxels only (as the occlusion query runs it).
            let mut voxels = Vec::new();
            let mut dda = Dda::new(&geom, p, d, 0.0, len);
            while let Some(v) = dda.next_voxel() {
                if is_empty(v) {
                    dda.skip_block(v.map(|x| x / size), size);
                } else {
                    voxels.push(v);
                }
            }
            assert_eq!(voxels, all.iter().map(|st| st.voxel).collect::<Vec<_>>(), "case {case}: next_voxel");
            let mut marched = Vec::new();
            Dda::new(&geom, p, d, 0.0, len).march(size, |v| {
                if is_empty(v) {
                    return true;
                }
                marched.push(v);
                false
            });
            assert_eq!(marched, voxels, "case {case}: march");
            let plain: Vec<[u32; 3]> = Dda::new(&geom, p, d, 0.0, len).map(|st| st.voxel).collect();
            let mut by_voxel = Vec::new();
            let mut dda = Dda::new(&geom, p, d, 0.0, len);
            while let Some(v) = dda.next_voxel() {
                by_voxel.push(v);
            }
            assert_eq!(by_voxel, plain, "case {case}: next_voxel without skips");
            kept += all.len();
        }
        assert!(kept > 5000 && skipped_total > 2000, "the segments must cross empty and occupied blocks ({kept}, {skipped_total})");
    }

    /// Leaping over boxes of empty voxels (any box of voxels known empty that holds the current cell; the
    /// occlusion march's are one-sided, ahead of the segment) visits exactly the occupied voxels of the plain
    /// traversal, in order: random occupancy on a grid of odd dimensions, random segments (inside, crossing,
    /// on grid planes, along axes, through corners), every leap size from 1 voxel up.
    #[test]
    fn leaping_over_empty_boxes_keeps_the_occupied_steps_exactly() {
        let geom = GridGeom { origin: [-1.0, 0.5, 2.0], h: 0.25, dims: [23, 17, 29] };
        let [nx, ny, nz] = geom.dims.map(|d| d as i64);
        let mut k = 4242u64;
        let occupied: Vec<bool> = (0..nx * ny * nz).map(|_| rnd(&mut k) < 0.01).collect();
        let idx = |v: [i64; 3]| ((v[2] * ny + v[1]) * nx + v[0]) as usize;
        // Brute-force Chebyshev distance to the nearest occupied voxel (capped at 6).
        let cap = 6i64;
        let dist = |v: [u32; 3]| -> i64 {
            let v = v.map(|x| x as i64);
            let mut best = cap;
            for z in (v[2] - cap).max(0)..(v[2] + cap + 1).min(nz) {
                for y in (v[1] - cap).max(0)..(v[1] + cap + 1).min(ny) {
                    for x in (v[0] - cap).max(0)..(v[0] + cap + 1).min(nx) {
                        if occupied[idx([x, y, z])] {
                            best = best.min((x - v[0]).abs().max((y - v[1]).abs()).max((z - v[2]).abs()));
                        }
                    }
                }
            }
            best
        };
        let (mut kept, mut leaps) = (0usize, 0usize);
        for case in 0..1500 {
            let Some((p, d, len)) = awkward_segment(&geom, &mut k, case, 10.0, 4.0) else { continue };
            let is_occ = |v: [u32; 3]| occupied[idx(v.map(|x| x as i64))];
            let plain: Vec<[u32; 3]> = Dda::new(&geom, p, d, 0.0, len).map(|st| st.voxel).filter(|&v| is_occ(v)).collect();
            let mut marched = Vec::new();
            let min_leap = 2 + (case % 3) as i64;
            Dda::new(&geom, p, d, 0.0, len).march_boxes(|v, i| {
                assert_eq!(i, idx(v.map(|x| x as i64)), "case {case}: linear index of {v:?}");
                if is_occ(v) {
                    marched.push(v);
                    return None;
                }
                let r = dist(v);
                if r < min_leap {
                    return None;
                }
                leaps += 1;
                let r = r as u32 - 1;
                Some((v.map(|x| x.saturating_sub(r)), [0, 1, 2].map(|a| (v[a] + r).min(geom.dims[a] - 1))))
            });
            assert_eq!(marched, plain, "case {case}");
            kept += plain.len();
        }
        assert!(kept > 300 && leaps > 3000, "the segments must leap and meet occupied voxels ({kept}, {leaps})");
    }

    /// Oracle for [`Dda::skip_ahead`]: after each voxel of random awkward segments (inside, crossing, on grid planes,
    /// along axes, through corners; a grid of odd dimensions), skipping ahead by a random `r` from 0 to 15 leaves the
    /// traversal in the state (cell, face parameters, position, end) of [`Dda::skip_box`] of the box of the voxels up
    /// to `r − 1` ahead, clipped to the grid, bit for bit; the march goes on from there.
    #[test]
    fn skipping_ahead_is_skipping_the_box_ahead() {
        let geom = GridGeom { origin: [-1.0, 0.5, 2.0], h: 0.25, dims: [23, 17, 29] };
        let mut k = 9191u64;
        let (mut compared, mut moved) = (0usize, 0usize);
        for case in 0..3000 {
            let Some((p, d, len)) = awkward_segment(&geom, &mut k, case, 10.0, 4.0) else { continue };
            let mut dda = Dda::new(&geom, p, d, 0.0, len);
            while let Some(v) = dda.next_voxel() {
                let r = (rnd(&mut k) * 16.0) as u32;
                let back = d.map(|x| x < 0.0);
                let lo = [0, 1, 2].map(|a| if back[a] { v[a].saturating_sub(r.max(1) - 1) } else { v[a] });
                let hi = [0, 1, 2].map(|a| if back[a] { v[a] } else { (v[a] + r.max(1) - 1).min(geom.dims[a] - 1) });
                let (mut a, mut b) = (dda.clone(), dda.clone());
                a.skip_box(lo, hi);
                b.skip_ahead(v, r);
                let state = |x: &Dda| (x.cell, x.t.map(f64::to_bits), x.s.to_bits(), x.end.to_bits());
                assert_eq!(state(&b), state(&a), "case {case}, voxel {v:?}, r {r}");
                compared += 1;
                moved += (state(&a) != state(&dda)) as usize;
                dda = a;
            }
        }
        assert!(compared > 6000 && moved > 5000, "the segments must skip ({compared}, {moved})");
    }

    /// A segment along a grid line through voxel corners: no zero-length steps, each voxel once.
    #[test]
    fn dda_through_corners() {
        let geom = GridGeom { origin: [0.0; 3], h: 1.0, dims: [4, 4, 4] };
        let r = 1.0 / 3f64.sqrt();
        let steps: Vec<DdaStep> = Dda::new(&geom, [0.0; 3], [r, r, r], 0.0, 10.0).collect();
        let voxels: Vec<[u32; 3]> = steps.iter().map(|s| s.voxel).collect();
        assert_eq!(voxels, vec![[0, 0, 0], [1, 1, 1], [2, 2, 2], [3, 3, 3]]);
        for s in &steps {
            assert!((s.exit - s.enter - 3f64.sqrt()).abs() < 1e-9);
        }
    }
}
