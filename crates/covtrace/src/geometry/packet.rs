//! Leaf storage: primitives in packets of eight, structure-of-arrays, so that one AVX pass (or two
//! SSE passes, the x86_64 baseline) runs the watertight test (Woop et al. 2013) on eight triangles.
//! A packet holds either triangles only or references (analytic shapes, objects) only; unused
//! lanes are marked empty.
use super::triangle::{self, RayPrep};

pub const KIND_TRIANGLE: u32 = 0;
pub const KIND_ANALYTIC: u32 = 1;
pub const KIND_OBJECT: u32 = 2;
pub const KIND_EMPTY: u32 = 3;

/// Lanes per packet.
pub const LANES: usize = 8;

/// Rows 0-2: v0 x/y/z, 3-5: v1, 6-8: v2, one lane per triangle. Empty triangle lanes hold NaN
/// vertices, which fail every comparison of the test (their edge functions are never zero either).
#[derive(Clone, Copy, Debug)]
#[repr(C, align(64))]
pub struct Packet {
    /// Lane kinds; lane 0 is always used, so `kind[0]` tells a triangle packet. First, so that the
    /// kind test and the vertex rows share cache lines (the last line, shape and prim, is read on hits only).
    pub kind: [u32; LANES],
    pub v: [[f32; LANES]; 9],
    pub shape: [u32; LANES],
    /// Triangle index, or the analytic/object table index for references.
    pub prim: [u32; LANES],
}

const _: () = assert!(std::mem::size_of::<Packet>() == 384);

impl Packet {
    pub const EMPTY: Packet = Packet {
        kind: [KIND_EMPTY; LANES],
        v: [[f32::NAN; LANES]; 9],
        shape: [u32::MAX; LANES],
        prim: [0; LANES],
    };
    #[inline(always)]
    pub fn is_triangles(&self) -> bool {
        self.kind[0] == KIND_TRIANGLE
    }
    #[inline]
    pub fn vertex(&self, lane: usize, k: usize) -> [f32; 3] {
        [self.v[3 * k][lane], self.v[3 * k + 1][lane], self.v[3 * k + 2][lane]]
    }
}

/// Lanes of a half packet.
pub const LANES4: usize = 4;

/// A leaf of at most four triangles (86 % of Sponza's leaves): the rows of `Packet` four lanes
/// wide, so its test reads three cache lines instead of five and the packets take half the memory.
/// Triangles only; empty lanes hold NaN vertices as in `Packet`.
#[derive(Clone, Copy, Debug)]
#[repr(C, align(64))]
pub struct Packet4 {
    pub v: [[f32; LANES4]; 9],
    pub shape: [u32; LANES4],
    pub prim: [u32; LANES4],
}

const _: () = assert!(std::mem::size_of::<Packet4>() == 192);

impl Packet4 {
    /// Packs up to four triangles.
    pub fn new(tris: &[Prim]) -> Packet4 {
        assert!(tris.len() <= LANES4 && tris.iter().all(|p| p.kind == KIND_TRIANGLE));
        let mut pk = Packet4 { v: [[f32::NAN; LANES4]; 9], shape: [u32::MAX; LANES4], prim: [0; LANES4] };
        for (l, p) in tris.iter().enumerate() {
            for k in 0..3 {
                for a in 0..3 {
                    pk.v[3 * k + a][l] = p.v[k][a];
                }
            }
            pk.shape[l] = p.shape;
            pk.prim[l] = p.prim;
        }
        pk
    }
    #[inline]
    pub fn vertex(&self, lane: usize, k: usize) -> [f32; 3] {
        [self.v[3 * k][lane], self.v[3 * k + 1][lane], self.v[3 * k + 2][lane]]
    }
}

/// A triangle or reference before packing.
#[derive(Clone, Copy, Debug)]
pub struct Prim {
    pub v: [[f32; 3]; 3],
    pub shape: u32,
    pub prim: u32,
    pub kind: u32,
}

/// Packs primitives: triangles eight at a time, then references eight at a time.
pub fn pack(prims: &[Prim], out: &mut Vec<Packet>) {
    let tris: Vec<&Prim> = prims.iter().filter(|p| p.kind == KIND_TRIANGLE).collect();
    let refs: Vec<&Prim> = prims.iter().filter(|p| p.kind != KIND_TRIANGLE).collect();
    for chunk in tris.chunks(LANES) {
        let mut pk = Packet::EMPTY;
        for (l, p) in chunk.iter().enumerate() {
            for k in 0..3 {
                for a in 0..3 {
                    pk.v[3 * k + a][l] = p.v[k][a];
                }
            }
            pk.shape[l] = p.shape;
            pk.prim[l] = p.prim;
            pk.kind[l] = KIND_TRIANGLE;
        }
        out.push(pk);
    }
    for chunk in refs.chunks(LANES) {
        let mut pk = Packet::EMPTY;
        for (l, p) in chunk.iter().enumerate() {
            pk.shape[l] = p.shape;
            pk.prim[l] = p.prim;
            pk.kind[l] = p.kind;
        }
        out.push(pk);
    }
}

/// The closest (or, with `ANY`, some) triangle lane hit at t in (0, t_max): (lane, t, b1, b2).
/// Baseline x86_64: two four-wide SSE passes over the packet's halves.
#[cfg(target_arch = "x86_64")]
#[inline(always)]
pub fn intersect_sse<const ANY: bool>(pk: &Packet, r: &RayPrep, t_max: f32) -> Option<(usize, f32, f32, f32)> {
    let first = half4::<ANY>(pk, 0, r, t_max);
    if ANY && first.is_some() {
        return first;
    }
    // Lanes 4-7 hold NaN when the packet has four triangles or fewer.
    if pk.kind[4] != KIND_TRIANGLE {
        return first;
    }
    let tb = first.map_or(t_max, |b| b.1);
    half4::<ANY>(pk, 1, r, tb).or(first)
}

/// Lanes 4h..4h+4 with SSE: the closest (or, with `ANY`, some) hit.
#[cfg(target_arch = "x86_64")]
#[inline(always)]
fn half4<const ANY: bool>(pk: &Packet, h: usize, r: &RayPrep, t_max: f32) -> Option<(usize, f32, f32, f32)> {
    // SAFETY: rows of eight floats, 32-byte aligned; the half starts 4h floats in (16-byte aligned).
    let got = unsafe { sse4::<ANY>(pk.v.as_ptr().cast::<f32>().add(4 * h), LANES, r, t_max, |l, k| pk.vertex(l + 4 * h, k)) };
    got.map(|(l, t, b1, b2)| (l + 4 * h, t, b1, b2))
}

/// The closest (or, with `ANY`, some) lane hit of a half packet, in one SSE pass.
#[inline(always)]
pub fn intersect4<const ANY: bool>(pk: &Packet4, r: &RayPrep, t_max: f32) -> Option<(usize, f32, f32, f32)> {
    #[cfg(target_arch = "x86_64")]
    {
        // SAFETY: rows of four floats, 16-byte aligned (packet align 64, rows of 16 bytes).
        unsafe { sse4::<ANY>(pk.v.as_ptr().cast::<f32>(), LANES4, r, t_max, |l, k| pk.vertex(l, k)) }
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        scalar_lanes::<ANY>(LANES4, |l, k| pk.vertex(l, k), r, t_max)
    }
}

/// The watertight test on four lanes whose row `i` starts at `v + i * stride` (floats): lane
/// index in 0..4, distance and barycentrics. `vertex(lane, k)` serves the exact (scalar) lanes.
///
/// # Safety
/// Nine rows of at least four floats at `v + i * stride`, each 16-byte aligned.
#[cfg(target_arch = "x86_64")]
#[inline(always)]
unsafe fn sse4<const ANY: bool>(
    v: *const f32,
    stride: usize,
    r: &RayPrep,
    t_max: f32,
    vertex: impl Fn(usize, usize) -> [f32; 3],
) -> Option<(usize, f32, f32, f32)> {
    use std::arch::x86_64::*;
    let [kx, ky, kz] = r.k;
    // Macros, not closures (see `intersect_avx`); `k` holds a permutation of 0..3, so every row
    // index is below 9.
    macro_rules! row {
        ($i:expr) => {
            _mm_load_ps(v.add(($i) * stride))
        };
    }
    let (ox, oy, oz) = (_mm_set1_ps(r.ok[0]), _mm_set1_ps(r.ok[1]), _mm_set1_ps(r.ok[2]));
    let (sx, sy, sz) = (_mm_set1_ps(r.s.x), _mm_set1_ps(r.s.y), _mm_set1_ps(r.s.z));
    // Vertex k relative to the origin, permuted (x, y, z) = (kx, ky, kz), then sheared.
    macro_rules! vert {
        ($k:expr) => {{
            let az = _mm_sub_ps(row!(3 * $k + kz), oz);
            let ax = _mm_sub_ps(_mm_sub_ps(row!(3 * $k + kx), ox), _mm_mul_ps(sx, az));
            let ay = _mm_sub_ps(_mm_sub_ps(row!(3 * $k + ky), oy), _mm_mul_ps(sy, az));
            (ax, ay, _mm_mul_ps(sz, az))
        }};
    }
    let (ax, ay, az) = vert!(0);
    let (bx, by, bz) = vert!(1);
    let (cx, cy, cz) = vert!(2);
    let u = _mm_sub_ps(_mm_mul_ps(cx, by), _mm_mul_ps(cy, bx));
    let v = _mm_sub_ps(_mm_mul_ps(ax, cy), _mm_mul_ps(ay, cx));
    let w = _mm_sub_ps(_mm_mul_ps(bx, ay), _mm_mul_ps(by, ax));
    let zero = _mm_setzero_ps();
    let any_neg = _mm_or_ps(_mm_or_ps(_mm_cmplt_ps(u, zero), _mm_cmplt_ps(v, zero)), _mm_cmplt_ps(w, zero));
    let any_pos = _mm_or_ps(_mm_or_ps(_mm_cmpgt_ps(u, zero), _mm_cmpgt_ps(v, zero)), _mm_cmpgt_ps(w, zero));
    let any_zero = _mm_or_ps(_mm_or_ps(_mm_cmpeq_ps(u, zero), _mm_cmpeq_ps(v, zero)), _mm_cmpeq_ps(w, zero));
    let det = _mm_add_ps(_mm_add_ps(u, v), w);
    let t_scaled = _mm_add_ps(_mm_add_ps(_mm_mul_ps(u, az), _mm_mul_ps(v, bz)), _mm_mul_ps(w, cz));
    let sign = _mm_and_ps(det, _mm_set1_ps(-0.0));
    let abs_det = _mm_andnot_ps(_mm_set1_ps(-0.0), det);
    let ts = _mm_xor_ps(t_scaled, sign);
    let in_range = _mm_and_ps(_mm_cmpgt_ps(ts, zero), _mm_cmplt_ps(ts, _mm_mul_ps(_mm_set1_ps(t_max), abs_det)));
    let inside = _mm_andnot_ps(_mm_and_ps(any_neg, any_pos), _mm_cmpneq_ps(det, zero));
    // The division's rounding may still reach 0 or t_max: the scalar test's `t` checks.
    let t = _mm_div_ps(t_scaled, det);
    let t_ok = _mm_and_ps(_mm_cmpgt_ps(t, zero), _mm_cmplt_ps(t, _mm_set1_ps(t_max)));
    // Lanes with an edge function exactly zero: decided in double precision (scalar path).
    let exact = _mm_movemask_ps(any_zero) as u32;
    let valid = _mm_movemask_ps(_mm_and_ps(_mm_and_ps(inside, in_range), t_ok)) as u32 & !exact;
    let mut ts_ = [0.0f32; 4];
    _mm_storeu_ps(ts_.as_mut_ptr(), t);
    let mut best = pick::<ANY, 4>(valid, &ts_, t_max).map(|l| {
        let mut vs = [0.0f32; 4];
        let mut ws = [0.0f32; 4];
        let mut ds = [0.0f32; 4];
        _mm_storeu_ps(vs.as_mut_ptr(), v);
        _mm_storeu_ps(ws.as_mut_ptr(), w);
        _mm_storeu_ps(ds.as_mut_ptr(), det);
        let inv = 1.0 / ds[l];
        (l, ts_[l], vs[l] * inv, ws[l] * inv)
    });
    if exact != 0 && !(ANY && best.is_some()) {
        best = exact_lanes::<ANY>(&vertex, exact, r, t_max, best);
    }
    best
}

/// The same test on all eight lanes in one AVX pass.
///
/// # Safety
/// The CPU must support AVX (called from the AVX2-compiled traversal only).
#[cfg(target_arch = "x86_64")]
#[inline(always)]
pub unsafe fn intersect_avx<const ANY: bool>(pk: &Packet, r: &RayPrep, t_max: f32) -> Option<(usize, f32, f32, f32)> {
    use std::arch::x86_64::*;
    let [kx, ky, kz] = r.k;
    // Macros, not closures: a closure is compiled without AVX and could not inline the intrinsics.
    // Rows are 32-byte aligned (packet align 64, rows of 32 bytes); `k` is a permutation of 0..3.
    macro_rules! row {
        ($i:expr) => {
            _mm256_load_ps(pk.v.get_unchecked($i).as_ptr())
        };
    }
    let (ox, oy, oz) = (_mm256_set1_ps(r.ok[0]), _mm256_set1_ps(r.ok[1]), _mm256_set1_ps(r.ok[2]));
    let (sx, sy, sz) = (_mm256_set1_ps(r.s.x), _mm256_set1_ps(r.s.y), _mm256_set1_ps(r.s.z));
    macro_rules! vert {
        ($k:expr) => {{
            let az = _mm256_sub_ps(row!(3 * $k + kz), oz);
            let ax = _mm256_sub_ps(_mm256_sub_ps(row!(3 * $k + kx), ox), _mm256_mul_ps(sx, az));
            let ay = _mm256_sub_ps(_mm256_sub_ps(row!(3 * $k + ky), oy), _mm256_mul_ps(sy, az));
            (ax, ay, _mm256_mul_ps(sz, az))
        }};
    }
    let (ax, ay, az) = vert!(0);
    let (bx, by, bz) = vert!(1);
    let (cx, cy, cz) = vert!(2);
    let u = _mm256_sub_ps(_mm256_mul_ps(cx, by), _mm256_mul_ps(cy, bx));
    let v = _mm256_sub_ps(_mm256_mul_ps(ax, cy), _mm256_mul_ps(ay, cx));
    let w = _mm256_sub_ps(_mm256_mul_ps(bx, ay), _mm256_mul_ps(by, ax));
    let zero = _mm256_setzero_ps();
    macro_rules! lt {
        ($a:expr) => {
            _mm256_cmp_ps::<_CMP_LT_OQ>($a, zero)
        };
    }
    macro_rules! gt {
        ($a:expr) => {
            _mm256_cmp_ps::<_CMP_GT_OQ>($a, zero)
        };
    }
    macro_rules! eq {
        ($a:expr) => {
            _mm256_cmp_ps::<_CMP_EQ_OQ>($a, zero)
        };
    }
    let any_neg = _mm256_or_ps(_mm256_or_ps(lt!(u), lt!(v)), lt!(w));
    let any_pos = _mm256_or_ps(_mm256_or_ps(gt!(u), gt!(v)), gt!(w));
    let any_zero = _mm256_or_ps(_mm256_or_ps(eq!(u), eq!(v)), eq!(w));
    let det = _mm256_add_ps(_mm256_add_ps(u, v), w);
    let t_scaled = _mm256_add_ps(_mm256_add_ps(_mm256_mul_ps(u, az), _mm256_mul_ps(v, bz)), _mm256_mul_ps(w, cz));
    let sign = _mm256_and_ps(det, _mm256_set1_ps(-0.0));
    let abs_det = _mm256_andnot_ps(_mm256_set1_ps(-0.0), det);
    let ts = _mm256_xor_ps(t_scaled, sign);
    let tm = _mm256_set1_ps(t_max);
    let in_range = _mm256_and_ps(gt!(ts), _mm256_cmp_ps::<_CMP_LT_OQ>(ts, _mm256_mul_ps(tm, abs_det)));
    let inside = _mm256_andnot_ps(_mm256_and_ps(any_neg, any_pos), _mm256_cmp_ps::<_CMP_NEQ_UQ>(det, zero));
    let exact = _mm256_movemask_ps(any_zero) as u32;
    if ANY {
        // Shadow rays: no vector division; the candidates' distances (the same quotient as below,
        // so the same lanes pass) and barycentrics only for lanes that may end the query.
        let mut m = _mm256_movemask_ps(_mm256_and_ps(inside, in_range)) as u32 & !exact;
        if m != 0 {
            let mut tsc = [0.0f32; LANES];
            let mut ds = [0.0f32; LANES];
            _mm256_storeu_ps(tsc.as_mut_ptr(), t_scaled);
            _mm256_storeu_ps(ds.as_mut_ptr(), det);
            while m != 0 {
                let l = m.trailing_zeros() as usize;
                m &= m - 1;
                let t = tsc[l] / ds[l];
                if t > 0.0 && t < t_max {
                    let mut vs = [0.0f32; LANES];
                    let mut ws = [0.0f32; LANES];
                    _mm256_storeu_ps(vs.as_mut_ptr(), v);
                    _mm256_storeu_ps(ws.as_mut_ptr(), w);
                    let inv = 1.0 / ds[l];
                    return Some((l, t, vs[l] * inv, ws[l] * inv));
                }
            }
        }
        return if exact != 0 { exact_lanes::<ANY>(&|l, k| pk.vertex(l, k), exact, r, t_max, None) } else { None };
    }
    let t = _mm256_div_ps(t_scaled, det);
    let t_ok = _mm256_and_ps(gt!(t), _mm256_cmp_ps::<_CMP_LT_OQ>(t, tm));
    let valid = _mm256_movemask_ps(_mm256_and_ps(_mm256_and_ps(inside, in_range), t_ok)) as u32 & !exact;
    let mut ts_ = [0.0f32; LANES];
    _mm256_storeu_ps(ts_.as_mut_ptr(), t);
    let mut best = None;
    if let Some(l) = pick::<ANY, LANES>(valid, &ts_, t_max) {
        let mut vs = [0.0f32; LANES];
        let mut ws = [0.0f32; LANES];
        let mut ds = [0.0f32; LANES];
        _mm256_storeu_ps(vs.as_mut_ptr(), v);
        _mm256_storeu_ps(ws.as_mut_ptr(), w);
        _mm256_storeu_ps(ds.as_mut_ptr(), det);
        let inv = 1.0 / ds[l];
        best = Some((l, ts_[l], vs[l] * inv, ws[l] * inv));
    }
    if exact != 0 && !(ANY && best.is_some()) {
        best = exact_lanes::<ANY>(&|l, k| pk.vertex(l, k), exact, r, t_max, best);
    }
    best
}

/// Among the lanes of `valid`, the nearest (or with `ANY` the first) below `t_max`, by index.
#[cfg(target_arch = "x86_64")]
#[inline(always)]
fn pick<const ANY: bool, const N: usize>(valid: u32, t: &[f32; N], t_max: f32) -> Option<usize> {
    if valid == 0 {
        return None;
    }
    let mut m = valid;
    let mut best = None;
    let mut tb = t_max;
    while m != 0 {
        let l = m.trailing_zeros() as usize;
        m &= m - 1;
        if t[l] < tb {
            tb = t[l];
            best = Some(l);
            if ANY {
                break;
            }
        }
    }
    best
}

/// The lanes of `mask` by the scalar test (double precision on zero edge functions).
#[cfg(target_arch = "x86_64")]
#[cold]
#[inline(never)]
fn exact_lanes<const ANY: bool>(
    vertex: &impl Fn(usize, usize) -> [f32; 3],
    mask: u32,
    r: &RayPrep,
    t_max: f32,
    mut best: Option<(usize, f32, f32, f32)>,
) -> Option<(usize, f32, f32, f32)> {
    let mut m = mask;
    while m != 0 {
        let l = m.trailing_zeros() as usize;
        m &= m - 1;
        let tb = best.map_or(t_max, |b| b.1);
        if let Some((t, b1, b2)) = triangle::intersect(&vertex(l, 0), &vertex(l, 1), &vertex(l, 2), r, tb) {
            best = Some((l, t, b1, b2));
            if ANY {
                break;
            }
        }
    }
    best
}

/// Portable version: the scalar test lane by lane.
#[inline(always)]
pub fn intersect_scalar<const ANY: bool>(pk: &Packet, r: &RayPrep, t_max: f32) -> Option<(usize, f32, f32, f32)> {
    let n = pk.kind.iter().take_while(|&&k| k == KIND_TRIANGLE).count();
    scalar_lanes::<ANY>(n, |l, k| pk.vertex(l, k), r, t_max)
}

/// The scalar test on lanes 0..n (empty lanes' NaN vertices never hit).
#[inline(always)]
fn scalar_lanes<const ANY: bool>(
    n: usize,
    vertex: impl Fn(usize, usize) -> [f32; 3],
    r: &RayPrep,
    t_max: f32,
) -> Option<(usize, f32, f32, f32)> {
    let mut best: Option<(usize, f32, f32, f32)> = None;
    for l in 0..n {
        let tb = best.map_or(t_max, |b| b.1);
        if let Some((t, b1, b2)) = triangle::intersect(&vertex(l, 0), &vertex(l, 1), &vertex(l, 2), r, tb) {
            best = Some((l, t, b1, b2));
            if ANY {
                break;
            }
        }
    }
    best
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::math::{vec3, Vec3};

    /// The SSE and AVX tests and the half packet's agree with the scalar one on random triangles,
    /// rays, and exact vertex hits, for every lane count (empty lanes hold NaN).
    #[test]
    fn wide_tests_match_scalar() {
        let mut s = 5u64;
        let mut f = || {
            s = s.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            ((s >> 40) as f32) / (1u64 << 24) as f32 * 2.0 - 1.0
        };
        for it in 0..20000 {
            let n = 1 + it % LANES;
            let prims: Vec<Prim> = (0..n)
                .map(|i| Prim { v: std::array::from_fn(|_| [f(), f(), f()]), shape: 0, prim: i as u32, kind: KIND_TRIANGLE })
                .collect();
            let mut pk = Vec::new();
            pack(&prims, &mut pk);
            let o = vec3(f(), f(), f()) * 3.0;
            // Every fourth ray aims exactly at a vertex (edge functions hit zero).
            let target = if it % 4 == 0 { Vec3::from_array(prims[0].v[1]) } else { vec3(f(), f(), f()) * 0.5 };
            let r = RayPrep::new(o, target - o);
            let t_max = if it % 3 == 0 { 0.7 } else { f32::INFINITY };
            let mut want: Option<(usize, f32, f32, f32)> = None;
            for (l, p) in prims.iter().enumerate() {
                let tb = want.map_or(t_max, |b| b.1);
                if let Some((t, b1, b2)) = triangle::intersect(&p.v[0], &p.v[1], &p.v[2], &r, tb) {
                    want = Some((l, t, b1, b2));
                }
            }
            let check = |got: Option<(usize, f32, f32, f32)>, any: bool, what: &str| match (got, want) {
                (None, None) => {}
                (Some(g), Some(_)) if any => assert!(g.1 > 0.0 && g.1 < t_max, "{what} any-hit in range"),
                (Some(g), Some(w)) => {
                    assert_eq!(g.1, w.1, "{what}: same distance");
                    assert!((g.2 - w.2).abs() < 1e-5 && (g.3 - w.3).abs() < 1e-5, "{what}");
                }
                _ => panic!("iteration {it}: {what} {:?} vs scalar {:?}", got, want),
            };
            check(intersect_scalar::<false>(&pk[0], &r, t_max), false, "scalar packet");
            if n <= LANES4 {
                let half = Packet4::new(&prims);
                check(intersect4::<false>(&half, &r, t_max), false, "half packet");
                check(intersect4::<true>(&half, &r, t_max), true, "half packet any");
                check(scalar_lanes::<false>(n, |l, k| half.vertex(l, k), &r, t_max), false, "half packet scalar");
                if let (Some(g), Some(w)) = (intersect4::<false>(&half, &r, t_max), want) {
                    assert_eq!(g.0, w.0, "the same lane");
                    assert_eq!((half.shape[g.0], half.prim[g.0]), (0, g.0 as u32), "the hit lane's ids");
                }
            }
            check(intersect_scalar::<true>(&pk[0], &r, t_max), true, "scalar packet any");
            #[cfg(target_arch = "x86_64")]
            {
                check(intersect_sse::<false>(&pk[0], &r, t_max), false, "sse");
                check(intersect_sse::<true>(&pk[0], &r, t_max), true, "sse any");
                if std::is_x86_feature_detected!("avx") {
                    // SAFETY: AVX checked above.
                    check(unsafe { intersect_avx::<false>(&pk[0], &r, t_max) }, false, "avx");
                    check(unsafe { intersect_avx::<true>(&pk[0], &r, t_max) }, true, "avx any");
                }
            }
        }
    }
}
