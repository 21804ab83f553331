//! The sparse voxel storage shared by both grids, their parallel construction from surface samples, and
//! the ray march that turns per-voxel occluders into the occlusion window of a segment.
//!
//! Storage: a record per non-empty voxel and layer (layer 0: static shapes; layer 1 + k: moving shapes in
//! time bin k), found through a two-level map (8³-voxel bricks), so memory follows the surfaces, not the
//! volume.
//!
//! Construction passes, all parallel over fixed chunks of the global sample sequence and independent of
//! the thread schedule (samples are regenerated from their index; sums are in fixed point, minima are
//! atomic minima with index tie-breaks):
//! 1. the set of occupied (layer, voxel) keys;
//! 2. per voxel the second moment of normals `Σ n nᵀ`, the count, the sample closest to the centre and the
//!    rim sample closest to the centre (if the voxel holds a rim);
//! 3. whether the voxel's samples lie on one plane (the tangent plane of the sample closest to the centre:
//!    all within [`plane_tolerance`] of it, all face normals parallel to its normal), and (cone grid) the
//!    least aligned normal to the voxel's axis.
use super::dda::{Dda, GridGeom};
use super::sampling::{basis, SurfaceSampler};
use super::{OcclusionWindow, SharedMarch};
use crate::frequency::covariance::Vec3d;
use rayon::prelude::*;
use std::sync::atomic::{AtomicI64, AtomicU32, AtomicU64, Ordering};

const BRICK: u32 = 8;
const BRICK_VOXELS: usize = (BRICK * BRICK * BRICK) as usize;
const BRICK_WORDS: usize = BRICK_VOXELS / 64;
const EMPTY: u32 = u32::MAX;
/// Samples per parallel work item.
const CHUNK: u64 = 1 << 14;
/// Fixed-point scale of the accumulated `n nᵀ` entries (|entry| ≤ 1).
const FIXED: f64 = (1u64 << 30) as f64;
/// A voxel is planar when its samples' face normals are parallel to within `acos(1 − PLANE_COS)` (0.08°).
const PLANE_COS: f32 = 1e-6;
/// Plane tolerance: this fraction of the voxel size, plus [`PLANE_TOL_ULPS`] f32 spacings at the largest
/// coordinate of the grid (the rounding of the f32 sample points and of the traced end points).
const PLANE_TOL_H: f64 = 1e-3;
const PLANE_TOL_ULPS: f64 = 4.0;
/// The planar-voxel skip is disabled when the tolerance would exceed this fraction of the voxel size (a
/// grid far from the origin whose f32 round-off is not small against its voxels).
const PLANE_TOL_MAX_H: f64 = 1.0 / 8.0;
/// Distances of the empty-space field are capped here (a nibble; a leap then spans up to cap − 1 voxels ahead).
const DIST_CAP: u8 = 15;
const _: () = assert!(DIST_CAP <= 15, "a distance is a nibble");
/// The march leaps from voxels at least this far from every occupied voxel ahead (a leap costs several steps).
const LEAP_MIN: u32 = 4;
/// The field is kept when at least 1 / LEAP_SHARE of the (voxel, octant) pairs are leap starts.
const LEAP_SHARE: usize = 4;
/// Grids with more voxels keep no distance field (four bytes per voxel): their marches skip empty bricks only.
const DIST_MAX_VOXELS: usize = 1 << 23;

/// The distance within which a point counts as on a voxel's plane, for voxels of size `h` whose
/// coordinates reach `scale` in magnitude; `None` when that round-off is too large against `h` for the
/// planar-voxel skip to be sound.
pub(super) fn plane_tolerance(h: f64, scale: f64) -> Option<f64> {
    let x = scale.abs() as f32;
    let ulp = (f32::from_bits(x.to_bits() + 1) - x) as f64;
    let tol = PLANE_TOL_H * h + PLANE_TOL_ULPS * ulp;
    (tol.is_finite() && tol <= PLANE_TOL_MAX_H * h).then_some(tol)
}

/// What a grid stores per voxel and how it decides occlusion.
pub(super) trait VoxelModel: Copy + Send + Sync + std::fmt::Debug {
    /// Whether construction needs pass 3 (the aperture around [`VoxelModel::axis`]).
    const NEEDS_APERTURE: bool;
    /// From the normalised second moment of the voxel's normals (`[xx, xy, xz, yy, yz, zz]`, trace 1) and
    /// the sample closest to the voxel centre.
    fn from_moment(m: [f64; 6], closest: Vec3d) -> Self;
    fn axis(&self) -> Vec3d;
    fn set_aperture(&mut self, min_abs_cos: f64);
    /// Whether the voxel occludes a ray of unit direction `d` (tangent basis `u, v`): then the occluder's
    /// normal direction in the plane orthogonal to `d` (sign arbitrary; zero if it has none).
    fn occludes(&self, d: Vec3d, u: Vec3d, v: Vec3d, threshold: f64) -> Option<Vec3d>;
    fn closest(&self) -> Vec3d;
}

#[derive(Clone, Debug, Default)]
struct BrickMap {
    bdims: [u32; 3],
    top: Vec<u32>,
    bricks: Vec<[u32; BRICK_VOXELS]>,
    /// Per brick, one bit per voxel (bit `l` of the local slot `l`): set when the voxel has a record.
    occupied: Vec<[u64; BRICK_WORDS]>,
}

impl BrickMap {
    fn new(dims: [u32; 3]) -> BrickMap {
        let bdims = dims.map(|d| d.div_ceil(BRICK));
        BrickMap { bdims, top: vec![EMPTY; bdims.iter().map(|&b| b as usize).product()], bricks: Vec::new(), occupied: Vec::new() }
    }
    #[inline]
    fn slots(&self, c: [u32; 3]) -> (usize, usize) {
        let b = c.map(|x| x / BRICK);
        let l = c.map(|x| x % BRICK);
        (
            ((b[2] * self.bdims[1] + b[1]) * self.bdims[0] + b[0]) as usize,
            ((l[2] * BRICK + l[1]) * BRICK + l[0]) as usize,
        )
    }
    fn set(&mut self, c: [u32; 3], v: u32) {
        let (t, l) = self.slots(c);
        if self.top[t] == EMPTY {
            self.top[t] = self.bricks.len() as u32;
            self.bricks.push([EMPTY; BRICK_VOXELS]);
            self.occupied.push([0; BRICK_WORDS]);
        }
        let b = self.top[t] as usize;
        self.bricks[b][l] = v;
        if v == EMPTY {
            self.occupied[b][l / 64] &= !(1u64 << (l % 64));
        } else {
            self.occupied[b][l / 64] |= 1u64 << (l % 64);
        }
    }
    fn memory(&self) -> usize {
        self.top.capacity() * 4 + self.bricks.capacity() * BRICK_VOXELS * 4 + self.occupied.capacity() * BRICK_WORDS * 8
    }
}

/// Build statistics of a grid.
#[derive(Clone, Copy, Debug, Default, serde::Serialize)]
pub struct GridStats {
    pub dims: [u32; 3],
    pub voxel_size: f64,
    /// Surface samples drawn (each regenerated once per construction pass).
    pub samples: u64,
    /// Samples per unit area, times the voxel face area: the requested samples per surface voxel, or less
    /// when the sample budget capped it.
    pub samples_per_voxel: f64,
    /// Non-empty voxels, all layers.
    pub occupied_voxels: usize,
    /// Time bins of moving shapes (0: nothing moves).
    pub time_bins: u32,
    pub memory_bytes: usize,
    pub build_seconds: f64,
}

/// A moving stand-in sample: its world velocity (scene units per scene time) at `time`, the scene time it was
/// sampled at.
#[derive(Clone, Copy, Debug, Default)]
struct StandInMotion {
    v: [f32; 3],
    time: f32,
}

/// A marched segment `o + s·d`, `0 < s < length`, with the tangent basis `(u, v)` of `d` and its end point.
#[derive(Clone, Copy)]
struct Segment {
    o: Vec3d,
    d: Vec3d,
    u: Vec3d,
    v: Vec3d,
    end: Vec3d,
    length: f64,
    /// The end surfaces' normals, turned toward the segment (the start's along `d`, the end's against it);
    /// zero where there is no surface.
    n0: Vec3d,
    n1: Vec3d,
    /// The query's scene time.
    time: f64,
}

pub(super) struct VoxelGrid<R> {
    pub geom: GridGeom,
    /// One map per layer.
    maps: Vec<BrickMap>,
    records: Vec<R>,
    /// Per record, its rim sample closest to the voxel centre (if it holds a rim): the occluder's edge, a
    /// second candidate for the point of the voxel nearest to a passing ray (see [`VoxelGrid::occlusion`]).
    rims: Vec<Option<[f32; 3]>>,
    /// Per record, the motion of its stand-ins `[closest, rim]`: zero in the static layer, empty when nothing
    /// moves. A query moves each stand-in to its own time, and the window carries the velocities
    /// (`Covariance::occlude_moving_half_planes`).
    motions: Vec<[StandInMotion; 2]>,
    /// Per record, the unit normal of the plane holding all its samples (through `R::closest`), or zero
    /// when they are not on one plane.
    planes: Vec<[f32; 3]>,
    /// Distance within which a point counts as on a voxel's plane (scene units; 0 when the skip is disabled,
    /// see [`plane_tolerance`]).
    pub plane_tol: f64,
    shutter: (f64, f64),
    bins: u32,
    pub threshold: f64,
    /// Per voxel (`lin` order), the forward distances of [`octant_field`] (a nibble per direction octant) to
    /// the voxels with a record in any layer; empty for grids over [`DIST_MAX_VOXELS`].
    dist: Vec<u32>,
}

impl<R> std::fmt::Debug for VoxelGrid<R> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("VoxelGrid")
            .field("geom", &self.geom)
            .field("layers", &self.maps.len())
            .field("records", &self.records.len())
            .field("threshold", &self.threshold)
            .finish()
    }
}

#[inline]
fn lin(geom: &GridGeom, c: [u32; 3]) -> u64 {
    ((c[2] as u64 * geom.dims[1] as u64) + c[1] as u64) * geom.dims[0] as u64 + c[0] as u64
}

fn unlin(geom: &GridGeom, k: u64) -> [u32; 3] {
    let (nx, ny) = (geom.dims[0] as u64, geom.dims[1] as u64);
    [(k % nx) as u32, ((k / nx) % ny) as u32, (k / (nx * ny)) as u32]
}

/// Per voxel `v` (`lin` order), for each direction octant `o` (bit `k` set: travel toward −axis `k`, sign
/// `s_k = −1`, else `+1`) in the nibble `o` (bits `4o..4o + 4`): the forward Chebyshev distance
/// `min max_k s_k (w_k − v_k)` over the occupied voxels `w` (any layer of the `keys`) with every
/// `s_k (w_k − v_k) ≥ 0`, capped at [`DIST_CAP`]. For `r` there, the box of the voxels at most `r − 1` ahead of `v`
/// along every axis (in the octant's directions) is empty: a segment travelling in that octant leaves it in one
/// leap, and what lies behind the segment (the surface it leaves) does not shorten the leap. Separable (the
/// `max` of the axes' offsets, minimised axis after axis), one-sided passes along x, then y, then z.
pub(super) fn octant_field(geom: &GridGeom, keys: &[u64]) -> Vec<u32> {
    let [nx, ny, nz] = geom.dims.map(|d| d as usize);
    let mut occ = vec![DIST_CAP; nx * ny * nz];
    for &k in keys {
        occ[(k & ((1 << 40) - 1)) as usize] = 0;
    }
    let mut out = vec![0u32; nx * ny * nz];
    for sx in 0..2 {
        let ax = forward_min_max(&occ, geom.dims, 0, sx == 1);
        for sy in 0..2 {
            let ay = forward_min_max(&ax, geom.dims, 1, sy == 1);
            for sz in 0..2 {
                let az = forward_min_max(&ay, geom.dims, 2, sz == 1);
                let shift = 4 * (sx | sy << 1 | sz << 2);
                out.par_iter_mut().zip(az.par_iter()).for_each(|(w, &r)| *w |= (r as u32) << shift);
            }
        }
    }
    out
}

/// `out(v) = min over j ≥ 0 of max(j, src(v ± j·e_axis))` (− when `back`) over the voxels of the grid, capped
/// at [`DIST_CAP`] (`src ≤ DIST_CAP`): one axis of the separable one-sided transform of [`octant_field`]. Each
/// line is scanned against the direction it looks in ([`LineScan`]): a fixed number of operations per voxel.
pub(super) fn forward_min_max(src: &[u8], dims: [u32; 3], axis: usize, back: bool) -> Vec<u8> {
    let [nx, ny, nz] = dims.map(|d| d as usize);
    let plane = nx * ny;
    let mut out = vec![0u8; src.len()];
    let at = |i: usize, len: usize| if back { i } else { len - 1 - i };
    match axis {
        0 => out.par_chunks_mut(nx).zip(src.par_chunks(nx)).for_each(|(o, s)| {
            let mut line = LineScan::new();
            for i in 0..nx {
                o[at(i, nx)] = line.step(s[at(i, nx)]);
            }
        }),
        1 => out.par_chunks_mut(plane).zip(src.par_chunks(plane)).for_each(|(o, s)| {
            let mut lines = vec![LineScan::new(); nx];
            for i in 0..ny {
                let row = at(i, ny) * nx;
                for (x, line) in lines.iter_mut().enumerate() {
                    o[row + x] = line.step(s[row + x]);
                }
            }
        }),
        _ => {
            let mut lines = vec![LineScan::new(); plane];
            for i in 0..nz {
                let base = at(i, nz) * plane;
                for (p, line) in lines.iter_mut().enumerate() {
                    out[base + p] = line.step(src[base + p]);
                }
            }
        }
    }
    out
}

/// The scan of one line of [`forward_min_max`], one voxel back per step: `f(i) = min over j ≥ 0 of
/// max(j, a(i + j))` from `F = f(i + 1)`. Offsets `j ≥ 1` give `F` when some `a(i + j) ≤ F` with `1 ≤ j ≤ F`,
/// else `F + 1` (they give at least `F`: `max(j, ·) ≥ max(j − 1, ·)`; and `F`'s best offset plus one gives
/// `F + 1`), so `f(i) = min(a(i), that)`. The values of the 16 voxels ahead are kept as nibbles of a word
/// (voxels past the grid's end are [`DIST_CAP`]: empty), and the test is a lane-wise compare.
#[derive(Clone, Copy)]
struct LineScan {
    /// Nibble `j`: the value `j` voxels ahead of the current one.
    window: u64,
    f: u8,
}

impl LineScan {
    fn new() -> LineScan {
        LineScan { window: u64::MAX, f: DIST_CAP }
    }

    #[inline(always)]
    fn step(&mut self, a: u8) -> u8 {
        const BYTES: u64 = 0x0101_0101_0101_0101;
        self.window = self.window << 4 | a as u64;
        let f = self.f;
        let g = if f >= DIST_CAP {
            DIST_CAP
        } else {
            // Nibbles 1..=f as they are, the others 15 (> f); then per byte lane `v + 15 − f` has bit 4 clear iff v ≤ f.
            let ahead = ((1u64 << (4 * f as u32)) - 1) << 4;
            let w = self.window | !ahead;
            let add = (15 - f) as u64 * BYTES;
            let (even, odd) = ((w & 0x0f * BYTES) + add, ((w >> 4) & 0x0f * BYTES) + add);
            if even & odd & 0x10 * BYTES != 0x10 * BYTES { f } else { f + 1 }
        };
        self.f = a.min(g);
        self.f
    }
}

#[inline]
fn dot(a: Vec3d, b: Vec3d) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

impl<R: VoxelModel> VoxelGrid<R> {
    pub fn build(sampler: &SurfaceSampler, geom: GridGeom, shutter: (f64, f64), threshold: f64) -> (VoxelGrid<R>, GridStats) {
        let start = std::time::Instant::now();
        let total = sampler.total();
        let chunks = total.div_ceil(CHUNK);
        let range = |c: u64| c * CHUNK..((c + 1) * CHUNK).min(total);
        let key_of = |i: u64| -> Option<u64> {
            let s = sampler.sample(i);
            geom.voxel_of(s.p).map(|c| (s.layer as u64) << 40 | lin(&geom, c))
        };
        // Pass 1: occupied keys.
        let mut keys: Vec<u64> = (0..chunks)
            .into_par_iter()
            .flat_map_iter(|c| {
                let mut v: Vec<u64> = range(c).filter_map(key_of).collect();
                v.sort_unstable();
                v.dedup();
                v
            })
            .collect();
        keys.par_sort_unstable();
        keys.dedup();
        let n = keys.len();
        // Pass 2: moments, counts, closest samples.
        let moments: Vec<[AtomicI64; 6]> = (0..n).map(|_| Default::default()).collect();
        let counts: Vec<AtomicU32> = (0..n).map(|_| AtomicU32::new(0)).collect();
        let closest: Vec<AtomicU64> = (0..n).map(|_| AtomicU64::new(u64::MAX)).collect();
        let closest_rim: Vec<AtomicU64> = (0..n).map(|_| AtomicU64::new(u64::MAX)).collect();
        (0..chunks).into_par_iter().for_each(|c| {
            for i in range(c) {
                let s = sampler.sample(i);
                let Some(vox) = geom.voxel_of(s.p) else { continue };
                let k = (s.layer as u64) << 40 | lin(&geom, vox);
                let Ok(r) = keys.binary_search(&k) else { continue };
                let nn = s.n;
                let mut e = [nn[0] * nn[0], nn[0] * nn[1], nn[0] * nn[2], nn[1] * nn[1], nn[1] * nn[2], nn[2] * nn[2]];
                if s.rim {
                    // The circle of normals orthogonal to the tangent: (I − t tᵀ)/2.
                    e = [1.0 - e[0], -e[1], -e[2], 1.0 - e[3], -e[4], 1.0 - e[5]].map(|x| 0.5 * x);
                }
                for (a, x) in moments[r].iter().zip(e) {
                    a.fetch_add((x * FIXED).round() as i64, Ordering::Relaxed);
                }
                counts[r].fetch_add(1, Ordering::Relaxed);
                let ctr = geom.center(vox);
                let d2 = ((s.p[0] - ctr[0]).powi(2) + (s.p[1] - ctr[1]).powi(2) + (s.p[2] - ctr[2]).powi(2)) as f32;
                let key = (d2.to_bits() as u64) << 32 | (i & 0xffff_ffff);
                closest[r].fetch_min(key, Ordering::Relaxed);
                if s.rim {
                    closest_rim[r].fetch_min(key, Ordering::Relaxed);
                }
            }
        });
        // Per record: the model, and the reference plane (the closest sample's point and face normal).
        let (mut records, refs): (Vec<R>, Vec<(Vec3d, Vec3d)>) = (0..n)
            .into_par_iter()
            .map(|r| {
                let cnt = counts[r].load(Ordering::Relaxed).max(1) as f64;
                let m = moments[r].each_ref().map(|a| a.load(Ordering::Relaxed) as f64 / (FIXED * cnt));
                let tr = m[0] + m[3] + m[5];
                let m = if tr > 0.0 { m.map(|x| x / tr) } else { m };
                // The low 32 bits are the sample index modulo 2^32; the budget keeps indices below 2^32.
                let idx = closest[r].load(Ordering::Relaxed) & 0xffff_ffff;
                let s = sampler.sample(idx);
                (R::from_moment(m, s.p), (s.p, s.face))
            })
            .unzip();
        drop(moments);
        let rims: Vec<Option<[f32; 3]>> = closest_rim
            .iter()
            .map(|c| match c.load(Ordering::Relaxed) {
                u64::MAX => None,
                k => Some(sampler.sample(k & 0xffff_ffff).p.map(|x| x as f32)),
            })
            .collect();
        // Per record of a moving layer, the world velocities of its two stand-ins (the sample closest to the
        // centre and the closest rim sample) and their samples' times; none when nothing moves.
        let motions: Vec<[StandInMotion; 2]> = if sampler.bins() == 0 {
            Vec::new()
        } else {
            let of = |c: u64| match c {
                u64::MAX => StandInMotion::default(),
                k => {
                    let i = k & 0xffff_ffff;
                    let v = sampler.velocity(i, sampler.sample(i).p).map(|x| x as f32);
                    StandInMotion { v, time: if v == [0.0; 3] { 0.0 } else { sampler.time(i) } }
                }
            };
            (0..n)
                .into_par_iter()
                .map(|r| {
                    if keys[r] >> 40 == 0 {
                        return [StandInMotion::default(); 2];
                    }
                    [of(closest[r].load(Ordering::Relaxed)), of(closest_rim[r].load(Ordering::Relaxed))]
                })
                .collect()
        };
        drop(closest_rim);
        // Pass 3: flatness against the reference plane; aperture of the cone around each voxel's axis.
        let scale = geom.origin.iter().chain(&geom.max_corner()).fold(0.0f64, |m, x| m.max(x.abs()));
        let plane_tol = plane_tolerance(geom.h, scale);
        let axes: Vec<Vec3d> = if R::NEEDS_APERTURE { records.iter().map(|r| r.axis()).collect() } else { Vec::new() };
        let min_cos: Vec<AtomicU32> =
            (0..if R::NEEDS_APERTURE { n } else { 0 }).map(|_| AtomicU32::new(1.0f32.to_bits())).collect();
        let off_plane: Vec<AtomicU32> = (0..n).map(|_| AtomicU32::new(0)).collect();
        let face_cos: Vec<AtomicU32> = (0..n).map(|_| AtomicU32::new(1.0f32.to_bits())).collect();
        (0..chunks).into_par_iter().for_each(|c| {
            for i in range(c) {
                let Some(k) = key_of(i) else { continue };
                let Ok(r) = keys.binary_search(&k) else { continue };
                let s = sampler.sample(i);
                let (q, nq) = refs[r];
                // Rounded up (distance) and down (cosine) so the f32 bounds hold the f64 values.
                let dev = dot(nq, [s.p[0] - q[0], s.p[1] - q[1], s.p[2] - q[2]]).abs() as f32;
                off_plane[r].fetch_max(dev.to_bits().saturating_add(1), Ordering::Relaxed);
                let fc = (dot(nq, s.face).abs() as f32).min(1.0);
                face_cos[r].fetch_min(fc.to_bits().saturating_sub(1), Ordering::Relaxed);
                if R::NEEDS_APERTURE {
                    // A rim's circle of normals always holds one orthogonal to the axis.
                    // Rounded down so the cone still contains the sample after the f32 rounding.
                    let c = if s.rim { 0.0 } else { (dot(s.n, axes[r]).abs() as f32).min(1.0) };
                    let c = f32::from_bits(c.to_bits().saturating_sub(1));
                    min_cos[r].fetch_min(c.to_bits(), Ordering::Relaxed);
                }
            }
        });
        for (r, m) in records.iter_mut().zip(&min_cos) {
            r.set_aperture(f32::from_bits(m.load(Ordering::Relaxed)) as f64);
        }
        let planes: Vec<[f32; 3]> = (0..n)
            .map(|r| {
                let dev = f32::from_bits(off_plane[r].load(Ordering::Relaxed)) as f64;
                let fc = f32::from_bits(face_cos[r].load(Ordering::Relaxed));
                let planar = plane_tol.is_some_and(|t| dev <= t) && fc >= 1.0 - PLANE_COS;
                if planar { refs[r].1.map(|x| x as f32) } else { [0.0; 3] }
            })
            .collect();
        let layers = sampler.layers as usize;
        let mut maps = vec![BrickMap::new(geom.dims); layers];
        for (r, &k) in keys.iter().enumerate() {
            maps[(k >> 40) as usize].set(unlin(&geom, k & ((1 << 40) - 1)), r as u32);
        }
        let plane_tol = plane_tol.unwrap_or(0.0);
        let mut dist = if geom.voxel_count() <= DIST_MAX_VOXELS { octant_field(&geom, &keys) } else { Vec::new() };
        // A grid with little room to leap (e.g. a flat scene, every voxel near its floor) marches cheaper
        // without the field (the brick skip and the occupancy bits cost less per step than the field lookup).
        let starts: usize = dist.iter().map(|&w| (0..8).filter(|o| (w >> (4 * o)) & 15 >= LEAP_MIN).count()).sum();
        if starts * LEAP_SHARE < 8 * dist.len() {
            dist = Vec::new();
        }
        let grid = VoxelGrid { geom, maps, records, rims, motions, planes, plane_tol, shutter, bins: sampler.bins(), threshold, dist };
        let stats = GridStats {
            dims: geom.dims,
            voxel_size: geom.h,
            samples: total,
            samples_per_voxel: 0.0,
            occupied_voxels: n,
            time_bins: grid.bins,
            memory_bytes: grid.memory(),
            build_seconds: start.elapsed().as_secs_f64(),
        };
        (grid, stats)
    }

    #[cfg(test)]
    pub(super) fn drop_distance_field(&mut self) {
        self.dist = Vec::new();
    }

    /// Whether voxel `c` has a record in some layer (for tests).
    #[cfg(test)]
    pub(super) fn has_record(&self, c: [u32; 3]) -> bool {
        let (t, l) = self.maps[0].slots(c);
        self.maps.iter().any(|m| m.top[t] != EMPTY && m.bricks[m.top[t] as usize][l] != EMPTY)
    }

    #[cfg(test)]
    pub(super) fn has_distance_field(&self) -> bool {
        !self.dist.is_empty()
    }

    pub fn memory(&self) -> usize {
        self.maps.iter().map(|m| m.memory()).sum::<usize>()
            + self.records.capacity() * std::mem::size_of::<R>()
            + self.rims.capacity() * std::mem::size_of::<Option<[f32; 3]>>()
            + self.motions.capacity() * std::mem::size_of::<[StandInMotion; 2]>()
            + self.planes.capacity() * std::mem::size_of::<[f32; 3]>()
            + self.dist.capacity() * 4
    }

    /// The layer of moving shapes at `time` (bins over the shutter; times outside go to the nearest bin).
    #[inline]
    fn time_layer(&self, time: f64) -> Option<usize> {
        if self.bins == 0 {
            return None;
        }
        let (a, b) = self.shutter;
        // The floor's bin: truncation after the clamp is the floor there (x < 0 clamps to 0 either way; no libm call).
        let k = (time - a) / (b - a) * self.bins as f64;
        let k = if k.is_finite() { k.clamp(0.0, self.bins as f64 - 1.0) as usize } else { 0 };
        Some(1 + k)
    }

    /// The occlusion window of `o + s·d`, `0 < s < length`: ray march, skipping the voxels that contain the
    /// segment's end points (their surfaces are the ones the path bounces on) and the planar voxels whose
    /// plane holds one end point but not the other: the segment meets that plane only at its end, so
    /// nothing on it can occlude the segment (an area light's own face and rim, seen by a segment leaving
    /// it). Curved surfaces are not planar voxels: their leaks (the normal grid's fig. 4.11) remain.
    ///
    /// An occluding voxel stands for its occluder by the nearer to the ray of two samples: the one closest to
    /// the voxel centre (§4.3.2's stored sample) and, if the voxel holds a rim, the rim sample closest to the
    /// centre. A ray that passes a flat blocker passes its edge: the face sample closest to the centre can lie
    /// a voxel's width inside the face, which put the soft shadow's occluder 0.019 too far from the ray
    /// and 0.009 too early along it (fig. 4.10, grid 64).
    pub fn occlusion(&self, o: Vec3d, d: Vec3d, length: f64, time: f64, normals: [Option<Vec3d>; 2]) -> Option<OcclusionWindow> {
        self.occlusion_in(o, d, length, time, normals, None)
    }

    /// [`VoxelGrid::occlusion`], and with `shared` the march kept there when the segment's end cells and layer
    /// are its key (else this march is kept): see [`OcclusionField::occlusion_shared`](super::OcclusionField::occlusion_shared).
    #[inline]
    pub fn occlusion_in(
        &self,
        o: Vec3d,
        d: Vec3d,
        length: f64,
        time: f64,
        normals: [Option<Vec3d>; 2],
        shared: Option<&mut SharedMarch>,
    ) -> Option<OcclusionWindow> {
        if !(length > 0.0) || !d.iter().all(|x| x.is_finite()) || !o.iter().all(|x| x.is_finite()) {
            return None;
        }
        // Each end's normal turned toward the segment; none for a surface the segment runs along.
        let toward = |n: Option<Vec3d>, sign: f64| match n {
            Some(n) if n.iter().all(|x| x.is_finite()) => {
                let c = sign * dot(n, d);
                if c > 0.0 { n } else if c < 0.0 { n.map(|x| -x) } else { [0.0; 3] }
            }
            _ => [0.0; 3],
        };
        let (n0, n1) = (toward(normals[0], 1.0), toward(normals[1], -1.0));
        let tl = self.time_layer(time);
        let (u, v) = basis(d);
        let end = [0, 1, 2].map(|k| o[k] + length * d[k]);
        let p0 = self.geom.voxel_of(o);
        let p1 = self.geom.voxel_of(end);
        let seg = Segment { o, d, u, v, end, length, n0, n1, time };
        let mut win: Option<OcclusionWindow> = None;
        let (layers, nl) = match tl {
            Some(l) => ([0, l], 2),
            None => ([0, 0], 1),
        };
        // A voxel's record in the static (i = 0) or the time layer (1), from its brick and place in the brick.
        let record = |i: usize, (t, l): (usize, usize)| {
            let m = &self.maps[layers[i]];
            if i < nl && m.top[t] != EMPTY { m.bricks[m.top[t] as usize][l] } else { EMPTY }
        };
        // The kept march, if both ends of this segment lie within `SharedMarch::REACH` voxels of its ends (each axis)
        // and, without the distance field, in its time layer (with the field the march visits the voxels occupied in
        // any layer, whatever the time); else the keeper of this march. This segment's own end voxels are skipped.
        let mut keep = None;
        if let Some(sh) = shared {
            let layer = if self.dist.is_empty() { tl } else { None };
            let r = SharedMarch::REACH * self.geom.h;
            let near = |a: Vec3d, b: Vec3d| (0..3).all(|k| (a[k] - b[k]).abs() <= r);
            if sh.from.is_some_and(|(a, b, l)| l == layer && near(a, o) && near(b, end)) {
                sh.shared += 1;
                for &voxel in &sh.voxels {
                    if Some(voxel) != p0 && Some(voxel) != p1 {
                        let slots = self.maps[0].slots(voxel);
                        self.add_records([record(0, slots), record(1, slots)], &seg, &mut win);
                    }
                }
                return win;
            }
            sh.marched += 1;
            sh.voxels.clear();
            sh.from = Some((o, end, layer));
            keep = Some(sh);
        }
        if !self.dist.is_empty() {
            // Much of a segment crosses empty space: from a voxel whose forward distance (in the segment's
            // direction octant) is r ≥ LEAP_MIN the march leaves the empty box of the voxels up to r − 1 ahead
            // in one leap (`Dda::skip_ahead`: the steps after it are unchanged, bit for bit), so exactly the
            // occupied voxels of the plain march are visited, in its order. An axis the segment does not
            // move along takes the + side (the march never leaves the voxel's slab there).
            let back = d.map(|x| x < 0.0);
            let shift = 4 * (back[0] as u32 | (back[1] as u32) << 1 | (back[2] as u32) << 2);
            Dda::new(&self.geom, o, d, 0.0, length).march_ahead(|voxel, index| {
                let r = (self.dist[index] >> shift) & 15;
                if r >= LEAP_MIN {
                    return r;
                }
                if r > 0 || Some(voxel) == p0 || Some(voxel) == p1 {
                    return 0;
                }
                if let Some(sh) = keep.as_deref_mut() {
                    sh.voxels.push(voxel);
                }
                let slots = self.maps[0].slots(voxel);
                self.add_records([record(0, slots), record(1, slots)], &seg, &mut win);
                0
            });
            return win;
        }
        // Much of a segment crosses empty bricks: the march leaves such a brick as soon as it enters it
        // (`Dda::skip_block`: the steps in the other bricks are unchanged, bit for bit). The brick's
        // emptiness is looked up once per brick entered.
        let mut brick = usize::MAX;
        let mut slots = [EMPTY; 2];
        // The layers' occupancy bits in the current brick (a layer without the brick: no bits): an empty
        // voxel costs a bit test.
        const NONE: [u64; BRICK_WORDS] = [0; BRICK_WORDS];
        let mut bits = [&NONE; 2];
        Dda::new(&self.geom, o, d, 0.0, length).march(BRICK, |voxel| {
            let (t, l) = self.maps[0].slots(voxel);
            if t != brick {
                brick = t;
                for i in 0..nl {
                    slots[i] = self.maps[layers[i]].top[t];
                    bits[i] = if slots[i] != EMPTY { &self.maps[layers[i]].occupied[slots[i] as usize] } else { &NONE };
                }
                if slots[..nl].iter().all(|&s| s == EMPTY) {
                    return true;
                }
            }
            if ((bits[0][l / 64] | bits[1][l / 64]) >> (l % 64)) & 1 == 0 || Some(voxel) == p0 || Some(voxel) == p1 {
                return false;
            }
            // Records of the static and the time layer.
            let record = |i: usize| if i < nl && slots[i] != EMPTY { self.maps[layers[i]].bricks[slots[i] as usize][l] } else { EMPTY };
            if let Some(sh) = keep.as_deref_mut() {
                sh.voxels.push(voxel);
            }
            self.add_records([record(0), record(1)], &seg, &mut win);
            false
        });
        win
    }

    /// Adds the occluders of a voxel's records to the window of the segment `seg` (see [`VoxelGrid::occlusion`]).
    #[inline(always)]
    fn add_records(&self, recs: [u32; 2], seg: &Segment, win: &mut Option<OcclusionWindow>) {
        let Segment { o, d, u, v, end, length, n0, n1, time } = *seg;
        for r in recs {
            if r == EMPTY {
                continue;
            }
            let rec = &self.records[r as usize];
            // A moving stand-in is moved (to first order) from its sample's time to the query's: a bin's
            // samples spread over its time range, and a fast occluder sweeps voxels within one bin.
            let motion = self.motions.get(r as usize);
            let at = |p: Vec3d, k: usize| match motion {
                Some(m) if m[k].v != [0.0; 3] => {
                    let dt = time - m[k].time as f64;
                    [0, 1, 2].map(|i| p[i] + m[k].v[i] as f64 * dt)
                }
                _ => p,
            };
            let q = at(rec.closest(), 0);
            // The planar-voxel skip first: it does not depend on the occlusion test, and is cheaper.
            let pn = self.planes[r as usize];
            if pn != [0.0; 3] {
                let on = |p: Vec3d| {
                    let n = pn.map(|x| x as f64);
                    dot(n, [p[0] - q[0], p[1] - q[1], p[2] - q[2]]).abs() <= self.plane_tol
                };
                if on(o) != on(end) {
                    continue;
                }
            }
            let Some(e) = rec.occludes(d, u, v, self.threshold) else { continue };
            let el = dot(e, e).sqrt();
            // Position along the ray, distance from it and edge normal of an occluder point `q`.
            let stand_in = |q: Vec3d| {
                let rel = [q[0] - o[0], q[1] - o[1], q[2] - o[2]];
                let s = dot(rel, d);
                // Offset of the occluder from the ray, orthogonal to it.
                let w = [rel[0] - s * d[0], rel[1] - s * d[1], rel[2] - s * d[2]];
                let wl = dot(w, w).sqrt();
                let (mut edge, dist) = if el > 1e-6 {
                    let e = e.map(|x| x / el);
                    (e, dot(w, e).abs())
                } else if wl > 0.0 {
                    (w.map(|x| x / wl), wl)
                } else {
                    (u, 0.0)
                };
                // From the occluder toward the ray: opposite to the offset `w`.
                if dot(edge, w) > 0.0 {
                    edge = edge.map(|x| -x);
                }
                (s, dist, edge, wl.max(dist))
            };
            // A stand-in that projects outside the open segment (at or behind its start, at or beyond its end)
            // is not between the end points: it is the surface the segment leaves or reaches (e.g. a thin
            // rotor blade's or a small hub's own faces, in the voxel next to the start), not an occluder.
            let between = |c: &(f64, f64, Vec3d, f64)| c.0 > 0.0 && c.0 < length;
            // Nor is a stand-in behind (or on) an end surface's tangent plane: the segment lies in front of
            // both, so that is the end surface itself on its convex side (see `OcclusionField::occlusion_between`).
            let in_front = |q: Vec3d| {
                (n0 == [0.0; 3] || dot(n0, [q[0] - o[0], q[1] - o[1], q[2] - o[2]]) > self.plane_tol)
                    && (n1 == [0.0; 3] || dot(n1, [q[0] - end[0], q[1] - end[1], q[2] - end[2]]) > self.plane_tol)
            };
            let mut best = Some(stand_in(q)).filter(|c| between(c) && in_front(q));
            let mut which = 0;
            if let Some(rim) = self.rims[r as usize] {
                let rq = at(rim.map(|x| x as f64), 1);
                let c = stand_in(rq);
                if between(&c) && best.map_or(true, |b| c.1 < b.1) && in_front(rq) {
                    best = Some(c);
                    which = 1;
                }
            }
            let Some((s, dist, edge, off)) = best else { continue };
            let vel = match motion {
                Some(m) => m[which].v.map(|x| x as f64),
                None => [0.0; 3],
            };
            match win {
                None => {
                    *win = Some(OcclusionWindow {
                        end_distances: [off, off],
                        velocity: vel,
                        end_velocities: [vel, vel],
                        ..OcclusionWindow::single(s, dist, edge)
                    })
                }
                Some(wd) => {
                    if s < wd.t_min || (s == wd.t_min && off < wd.end_distances[0]) {
                        wd.t_min = s;
                        wd.end_distances[0] = off;
                        wd.end_velocities[0] = vel;
                    }
                    if s > wd.t_max || (s == wd.t_max && off < wd.end_distances[1]) {
                        wd.t_max = s;
                        wd.end_distances[1] = off;
                        wd.end_velocities[1] = vel;
                    }
                    if dist < wd.distance {
                        wd.distance = dist;
                        wd.edge_normal = edge;
                        wd.t_nearest = s;
                        wd.velocity = vel;
                    }
                }
            }
        }
    }
}
