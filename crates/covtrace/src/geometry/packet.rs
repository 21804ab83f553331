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

/// SSE's vector operations for `watertight_lanes!` and `closest_lane!`, rows at `$v + i * $stride`.
#[cfg(target_arch = "x86_64")]
macro_rules! sse_ops {
    ($v:ident, $stride:ident) => {
        macro_rules! load { ($i:expr) => { _mm_load_ps($v.add(($i) * $stride)) }; }
        macro_rules! splat { ($a:expr) => { _mm_set1_ps($a) }; }
        macro_rules! sub { ($a:expr, $b:expr) => { _mm_sub_ps($a, $b) }; }
        macro_rules! mul { ($a:expr, $b:expr) => { _mm_mul_ps($a, $b) }; }
        macro_rules! add { ($a:expr, $b:expr) => { _mm_add_ps($a, $b) }; }
        macro_rules! div { ($a:expr, $b:expr) => { _mm_div_ps($a, $b) }; }
        macro_rules! and { ($a:expr, $b:expr) => { _mm_and_ps($a, $b) }; }
        macro_rules! or { ($a:expr, $b:expr) => { _mm_or_ps($a, $b) }; }
        macro_rules! andnot { ($a:expr, $b:expr) => { _mm_andnot_ps($a, $b) }; }
        macro_rules! xor { ($a:expr, $b:expr) => { _mm_xor_ps($a, $b) }; }
        macro_rules! lt { ($a:expr, $b:expr) => { _mm_cmplt_ps($a, $b) }; }
        macro_rules! gt { ($a:expr, $b:expr) => { _mm_cmpgt_ps($a, $b) }; }
        macro_rules! eq { ($a:expr, $b:expr) => { _mm_cmpeq_ps($a, $b) }; }
        macro_rules! ne { ($a:expr, $b:expr) => { _mm_cmpneq_ps($a, $b) }; }
        macro_rules! mask { ($a:expr) => { _mm_movemask_ps($a) as u32 }; }
        macro_rules! store { ($s:expr, $a:expr) => { _mm_storeu_ps($s.as_mut_ptr(), $a) }; }
    };
}

/// AVX's vector operations for `watertight_lanes!` and `closest_lane!`, rows of packet `$pk`
/// (32-byte aligned: packet align 64, rows of 32 bytes).
#[cfg(target_arch = "x86_64")]
macro_rules! avx_ops {
    ($pk:ident) => {
        macro_rules! load { ($i:expr) => { _mm256_load_ps($pk.v.get_unchecked($i).as_ptr()) }; }
        macro_rules! splat { ($a:expr) => { _mm256_set1_ps($a) }; }
        macro_rules! sub { ($a:expr, $b:expr) => { _mm256_sub_ps($a, $b) }; }
        macro_rules! mul { ($a:expr, $b:expr) => { _mm256_mul_ps($a, $b) }; }
        macro_rules! add { ($a:expr, $b:expr) => { _mm256_add_ps($a, $b) }; }
        macro_rules! div { ($a:expr, $b:expr) => { _mm256_div_ps($a, $b) }; }
        macro_rules! and { ($a:expr, $b:expr) => { _mm256_and_ps($a, $b) }; }
        macro_rules! or { ($a:expr, $b:expr) => { _mm256_or_ps($a, $b) }; }
        macro_rules! andnot { ($a:expr, $b:expr) => { _mm256_andnot_ps($a, $b) }; }
        macro_rules! xor { ($a:expr, $b:expr) => { _mm256_xor_ps($a, $b) }; }
        macro_rules! lt { ($a:expr, $b:expr) => { _mm256_cmp_ps::<_CMP_LT_OQ>($a, $b) }; }
        macro_rules! gt { ($a:expr, $b:expr) => { _mm256_cmp_ps::<_CMP_GT_OQ>($a, $b) }; }
        macro_rules! eq { ($a:expr, $b:expr) => { _mm256_cmp_ps::<_CMP_EQ_OQ>($a, $b) }; }
        macro_rules! ne { ($a:expr, $b:expr) => { _mm256_cmp_ps::<_CMP_NEQ_UQ>($a, $b) }; }
        macro_rules! mask { ($a:expr) => { _mm256_movemask_ps($a) as u32 }; }
        macro_rules! store { ($s:expr, $a:expr) => { _mm256_storeu_ps($s.as_mut_ptr(), $a) }; }
    };
}

/// The watertight test's candidates on one vector of lanes, written once for SSE and AVX: the
/// kernel first defines the vector operations (`sse_ops!`, `avx_ops!`: macros, not closures or
/// traits, which are compiled without AVX and could not inline the intrinsics). Gives
/// `(v, w, det, t_scaled, candidates, exact)`: the vector mask of lanes inside the triangle with a
/// scaled distance in (0, t_max), and the bits of lanes with an edge function exactly zero (decided
/// in double precision by the scalar test).
#[cfg(target_arch = "x86_64")]
macro_rules! watertight_lanes {
    ($r:expr, $t_max:expr) => {{
        let [kx, ky, kz] = $r.k;
        let o = (splat!($r.ok[0]), splat!($r.ok[1]), splat!($r.ok[2]));
        let s = (splat!($r.s.x), splat!($r.s.y), splat!($r.s.z));
        // Vertex k relative to the origin, permuted (x, y, z) = (kx, ky, kz), then sheared; `k` holds
        // a permutation of 0..3, so every row index is below 9.
        macro_rules! vert {
            ($k:expr) => {{
                let az = sub!(load!(3 * $k + kz), o.2);
                let ax = sub!(sub!(load!(3 * $k + kx), o.0), mul!(s.0, az));
                let ay = sub!(sub!(load!(3 * $k + ky), o.1), mul!(s.1, az));
                (ax, ay, mul!(s.2, az))
            }};
        }
        let (ax, ay, az) = vert!(0);
        let (bx, by, bz) = vert!(1);
        let (cx, cy, cz) = vert!(2);
        let u = sub!(mul!(cx, by), mul!(cy, bx));
        let v = sub!(mul!(ax, cy), mul!(ay, cx));
        let w = sub!(mul!(bx, ay), mul!(by, ax));
        let zero = splat!(0.0);
        let any_neg = or!(or!(lt!(u, zero), lt!(v, zero)), lt!(w, zero));
        let any_pos = or!(or!(gt!(u, zero), gt!(v, zero)), gt!(w, zero));
        let any_zero = or!(or!(eq!(u, zero), eq!(v, zero)), eq!(w, zero));
        let det = add!(add!(u, v), w);
        let t_scaled = add!(add!(mul!(u, az), mul!(v, bz)), mul!(w, cz));
        let sign = and!(det, splat!(-0.0));
        let abs_det = andnot!(splat!(-0.0), det);
        let ts = xor!(t_scaled, sign);
        let in_range = and!(gt!(ts, zero), lt!(ts, mul!(splat!($t_max), abs_det)));
        let inside = andnot!(and!(any_neg, any_pos), ne!(det, zero));
        (v, w, det, t_scaled, and!(inside, in_range), mask!(any_zero))
    }};
}

/// The closest (or, with `ANY`, some) of `$n` lanes among `watertight_lanes!`'s candidates, the exact
/// lanes by the scalar test (`$vertex(lane, k)`).
#[cfg(target_arch = "x86_64")]
macro_rules! closest_lane {
    ($n:expr, $any:expr, $lanes:expr, $vertex:expr, $r:expr, $t_max:expr) => {{
        let (v, w, det, t_scaled, candidates, exact) = $lanes;
        // The division's rounding may still reach 0 or t_max: the scalar test's `t` checks.
        let t = div!(t_scaled, det);
        let t_ok = and!(gt!(t, splat!(0.0)), lt!(t, splat!($t_max)));
        let valid = mask!(and!(candidates, t_ok)) & !exact;
        let mut ts = [0.0f32; $n];
        store!(ts, t);
        let mut best = pick::<$any, $n>(valid, &ts, $t_max).map(|l| {
            let (mut vs, mut ws, mut ds) = ([0.0f32; $n], [0.0f32; $n], [0.0f32; $n]);
            store!(vs, v);
            store!(ws, w);
            store!(ds, det);
            let inv = 1.0 / ds[l];
            (l, ts[l], vs[l] * inv, ws[l] * inv)
        });
        if exact != 0 && !($any && best.is_some()) {
            best = exact_lanes::<$any>($vertex, exact, $r, $t_max, best);
        }
        best
    }};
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
    let rows = v;
    sse_ops!(rows, stride);
    closest_lane!(4, ANY, watertight_lanes!(r, t_max), &vertex, r, t_max)
}

/// The same test on all eight lanes in one AVX pass.
///
/// # Safety
/// The CPU must support AVX (called from the AVX2-compiled traversal only).
#[cfg(target_arch = "x86_64")]
#[inline(always)]
pub unsafe fn intersect_avx<const ANY: bool>(pk: &Packet, r: &RayPrep, t_max: f32) -> Option<(usize, f32, f32, f32)> {
    use std::arch::x86_64::*;
    avx_ops!(pk);
    let lanes = watertight_lanes!(r, t_max);
    if ANY {
        // Shadow rays: no vector division; the candidates' distances (the same quotient as
        // `closest_lane!`'s, so the same lanes pass) and barycentrics only for lanes that may end the query.
        let (v, w, det, t_scaled, candidates, exact) = lanes;
        let mut m = mask!(candidates) & !exact;
        if m != 0 {
            let mut tsc = [0.0f32; LANES];
            let mut ds = [0.0f32; LANES];
            store!(tsc, t_scaled);
            store!(ds, det);
            while m != 0 {
                let l = m.trailing_zeros() as usize;
                m &= m - 1;
                let t = tsc[l] / ds[l];
                if t > 0.0 && t < t_max {
                    let mut vs = [0.0f32; LANES];
                    let mut ws = [0.0f32; LANES];
                    store!(vs, v);
                    store!(ws, w);
                    let inv = 1.0 / ds[l];
                    return Some((l, t, vs[l] * inv, ws[l] * inv));
                }
            }
        }
        return if exact != 0 { exact_lanes::<ANY>(&|l, k| pk.vertex(l, k), exact, r, t_max, None) } else { None };
    }
    closest_lane!(LANES, ANY, lanes, &|l, k| pk.vertex(l, k), r, t_max)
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
