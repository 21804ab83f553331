//! Leaf storage: primitives in packets of four, structure-of-arrays, so that one SSE pass runs
//! the watertight test (Woop et al. 2013) on four triangles. A packet holds either triangles
//! only or references (analytic shapes, objects) only; unused lanes are marked empty.
use super::triangle::{self, RayPrep};

pub const KIND_TRIANGLE: u32 = 0;
pub const KIND_ANALYTIC: u32 = 1;
pub const KIND_OBJECT: u32 = 2;
pub const KIND_EMPTY: u32 = 3;

/// Rows 0-2: v0 x/y/z, 3-5: v1, 6-8: v2, one lane per triangle. Empty triangle lanes hold NaN
/// vertices, which fail every comparison of the test.
#[derive(Clone, Copy, Debug)]
#[repr(C, align(64))]
pub struct Packet {
    pub v: [[f32; 4]; 9],
    pub shape: [u32; 4],
    /// Triangle index, or the analytic/object table index for references.
    pub prim: [u32; 4],
    pub kind: [u32; 4],
    /// Whether this is a triangle packet.
    pub triangles: u32,
    _pad: [u32; 3],
}

const _: () = assert!(std::mem::size_of::<Packet>() == 256);

impl Packet {
    pub const EMPTY: Packet = Packet {
        v: [[f32::NAN; 4]; 9],
        shape: [u32::MAX; 4],
        prim: [0; 4],
        kind: [KIND_EMPTY; 4],
        triangles: 0,
        _pad: [0; 3],
    };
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

/// Packs primitives: triangles four at a time, then references four at a time.
pub fn pack(prims: &[Prim], out: &mut Vec<Packet>) {
    let tris: Vec<&Prim> = prims.iter().filter(|p| p.kind == KIND_TRIANGLE).collect();
    let refs: Vec<&Prim> = prims.iter().filter(|p| p.kind != KIND_TRIANGLE).collect();
    for chunk in tris.chunks(4) {
        let mut pk = Packet { triangles: 1, ..Packet::EMPTY };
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
    for chunk in refs.chunks(4) {
        let mut pk = Packet::EMPTY;
        for (l, p) in chunk.iter().enumerate() {
            pk.shape[l] = p.shape;
            pk.prim[l] = p.prim;
            pk.kind[l] = p.kind;
        }
        out.push(pk);
    }
}

/// The closest (or, with `ANY`, some) triangle lane hit at t in (0, t_max):
/// (lane, t, b1, b2).
#[cfg(target_arch = "x86_64")]
#[inline(always)]
pub fn intersect4<const ANY: bool>(pk: &Packet, r: &RayPrep, t_max: f32) -> Option<(usize, f32, f32, f32)> {
    use std::arch::x86_64::*;
    let [kx, ky, kz] = r.k;
    let o = r.o.to_array();
    // SAFETY: SSE2 is part of the x86_64 baseline; rows are 16-byte aligned (packet align 64).
    unsafe {
        let row = |i: usize| _mm_load_ps(pk.v[i].as_ptr());
        let (ox, oy, oz) = (_mm_set1_ps(o[kx]), _mm_set1_ps(o[ky]), _mm_set1_ps(o[kz]));
        let (sx, sy, sz) = (_mm_set1_ps(r.s.x), _mm_set1_ps(r.s.y), _mm_set1_ps(r.s.z));
        // Vertex k relative to the origin, permuted (x, y, z) = (kx, ky, kz), then sheared.
        let vert = |k: usize| {
            let az = _mm_sub_ps(row(3 * k + kz), oz);
            let ax = _mm_sub_ps(_mm_sub_ps(row(3 * k + kx), ox), _mm_mul_ps(sx, az));
            let ay = _mm_sub_ps(_mm_sub_ps(row(3 * k + ky), oy), _mm_mul_ps(sy, az));
            (ax, ay, _mm_mul_ps(sz, az))
        };
        let (ax, ay, az) = vert(0);
        let (bx, by, bz) = vert(1);
        let (cx, cy, cz) = vert(2);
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
        let mut valid = _mm_movemask_ps(_mm_and_ps(inside, in_range)) as u32;
        // Lanes with an edge function exactly zero: decide in double precision (scalar path).
        let exact = _mm_movemask_ps(any_zero) as u32 & pk_valid_lanes(pk);
        if exact != 0 {
            valid &= !exact;
        }
        let mut best: Option<(usize, f32, f32, f32)> = None;
        if valid != 0 {
            let mut t = [0.0f32; 4];
            _mm_storeu_ps(t.as_mut_ptr(), _mm_div_ps(t_scaled, det));
            let mut m = valid;
            let mut tb = t_max;
            while m != 0 {
                let l = m.trailing_zeros() as usize;
                m &= m - 1;
                if t[l] > 0.0 && t[l] < tb {
                    tb = t[l];
                    best = Some((l, t[l], 0.0, 0.0));
                    if ANY {
                        break;
                    }
                }
            }
            if let Some((l, t, _, _)) = best {
                let mut us = [0.0f32; 4];
                let mut vs = [0.0f32; 4];
                let mut ds = [0.0f32; 4];
                _mm_storeu_ps(us.as_mut_ptr(), v);
                _mm_storeu_ps(vs.as_mut_ptr(), w);
                _mm_storeu_ps(ds.as_mut_ptr(), det);
                let inv = 1.0 / ds[l];
                best = Some((l, t, us[l] * inv, vs[l] * inv));
            }
        }
        if exact != 0 {
            let mut m = exact;
            while m != 0 {
                let l = m.trailing_zeros() as usize;
                m &= m - 1;
                let tb = best.map_or(t_max, |b| b.1);
                if let Some((t, b1, b2)) = triangle::intersect(&pk.vertex(l, 0), &pk.vertex(l, 1), &pk.vertex(l, 2), r, tb) {
                    best = Some((l, t, b1, b2));
                }
            }
        }
        best
    }
}

/// Lanes holding a triangle.
#[inline(always)]
fn pk_valid_lanes(pk: &Packet) -> u32 {
    (0..4).filter(|&l| pk.kind[l] == KIND_TRIANGLE).fold(0, |m, l| m | (1 << l))
}

#[cfg(not(target_arch = "x86_64"))]
#[inline(always)]
pub fn intersect4<const ANY: bool>(pk: &Packet, r: &RayPrep, t_max: f32) -> Option<(usize, f32, f32, f32)> {
    let mut best: Option<(usize, f32, f32, f32)> = None;
    for l in 0..4 {
        if pk.kind[l] != KIND_TRIANGLE {
            continue;
        }
        let tb = best.map_or(t_max, |b| b.1);
        if let Some((t, b1, b2)) = triangle::intersect(&pk.vertex(l, 0), &pk.vertex(l, 1), &pk.vertex(l, 2), r, tb) {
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

    /// The 4-wide test agrees with the scalar one on random triangles, rays, and exact edge hits.
    #[test]
    fn four_wide_matches_scalar() {
        let mut s = 5u64;
        let mut f = || {
            s = s.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            ((s >> 40) as f32) / (1u64 << 24) as f32 * 2.0 - 1.0
        };
        for it in 0..20000 {
            let n = 1 + it % 4;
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
            let got = intersect4::<false>(&pk[0], &r, t_max);
            match (got, want) {
                (None, None) => {}
                (Some(g), Some(w)) => {
                    assert_eq!(g.1, w.1, "same distance");
                    assert!((g.2 - w.2).abs() < 1e-5 && (g.3 - w.3).abs() < 1e-5);
                }
                _ => panic!("iteration {it}: 4-wide {:?} vs scalar {:?}", got, want),
            }
            assert_eq!(intersect4::<true>(&pk[0], &r, t_max).is_some(), want.is_some());
        }
    }
}
