//! 4-wide BVH collapsed from the binary SAH tree, with the four child boxes stored as
//! structure-of-arrays so that one SSE slab test checks all of them.
use super::bvh::Node;
use super::triangle::RayPrep;
use crate::math::{Bbox3, Vec3};

/// `child[i]`: an interior node index, `LEAF | first primitive` (with `count[i]` primitives), or
/// `EMPTY` (its box is inverted so it never hits).
pub const LEAF: u32 = 0x8000_0000;
pub const EMPTY: u32 = u32::MAX;

/// Bounds rows: min x, min y, min z, max x, max y, max z; each row holds the 4 children.
#[derive(Clone, Copy, Debug)]
#[repr(C, align(64))]
pub struct Node4 {
    pub b: [[f32; 4]; 6],
    pub child: [u32; 4],
    pub count: [u32; 4],
}

const _: () = assert!(std::mem::size_of::<Node4>() == 128);

impl Node4 {
    const EMPTY_NODE: Node4 = Node4 {
        b: [[f32::INFINITY; 4], [f32::INFINITY; 4], [f32::INFINITY; 4], [f32::NEG_INFINITY; 4], [f32::NEG_INFINITY; 4], [f32::NEG_INFINITY; 4]],
        child: [EMPTY; 4],
        count: [0; 4],
    };
    pub fn bbox(&self) -> Bbox3 {
        let mut r = Bbox3::EMPTY;
        for i in 0..4 {
            if self.child[i] != EMPTY {
                r = r.union(&Bbox3 {
                    min: Vec3 { x: self.b[0][i], y: self.b[1][i], z: self.b[2][i] },
                    max: Vec3 { x: self.b[3][i], y: self.b[4][i], z: self.b[5][i] },
                });
            }
        }
        r
    }
}

/// Collapses a binary BVH (as built by `bvh::build`) into 4-wide nodes, root first.
pub fn collapse(bin: &[Node]) -> Vec<Node4> {
    let mut out = Vec::with_capacity(bin.len() / 2 + 1);
    if bin.is_empty() {
        return out;
    }
    if bin[0].is_leaf() {
        let mut n = Node4::EMPTY_NODE;
        set_slot(&mut n, 0, &bin[0]);
        n.child[0] = LEAF | bin[0].offset;
        n.count[0] = bin[0].count;
        out.push(n);
    } else {
        collapse_rec(bin, 0, &mut out);
    }
    out
}

fn set_slot(n: &mut Node4, s: usize, b: &Node) {
    for a in 0..3 {
        n.b[a][s] = b.min[a];
        n.b[a + 3][s] = b.max[a];
    }
}

fn collapse_rec(bin: &[Node], i: usize, out: &mut Vec<Node4>) -> u32 {
    let me = out.len();
    out.push(Node4::EMPTY_NODE);
    let mut kids = vec![i + 1, bin[i].offset as usize];
    // Open the largest interior child until four children are reached.
    while kids.len() < 4 {
        let best = kids
            .iter()
            .enumerate()
            .filter(|(_, &c)| !bin[c].is_leaf())
            .max_by(|a, b| bin[*a.1].bbox().surface_area().total_cmp(&bin[*b.1].bbox().surface_area()));
        let Some((k, &c)) = best else { break };
        kids.swap_remove(k);
        kids.push(c + 1);
        kids.push(bin[c].offset as usize);
    }
    let mut node = Node4::EMPTY_NODE;
    for (s, &c) in kids.iter().enumerate() {
        set_slot(&mut node, s, &bin[c]);
        if bin[c].is_leaf() {
            node.child[s] = LEAF | bin[c].offset;
            node.count[s] = bin[c].count;
        } else {
            node.child[s] = collapse_rec(bin, c, out);
        }
    }
    out[me] = node;
    me as u32
}

/// Per-ray constants for the 4-wide slab test: near/far row per axis and broadcast values.
#[derive(Clone, Copy)]
pub struct Prep4 {
    near: [usize; 3],
    far: [usize; 3],
    o: [f32; 3],
    inv: [f32; 3],
}

impl Prep4 {
    #[inline(always)]
    pub fn new(r: &RayPrep) -> Prep4 {
        let near = std::array::from_fn(|a| if r.neg[a] { a + 3 } else { a });
        let far = std::array::from_fn(|a| if r.neg[a] { a } else { a + 3 });
        Prep4 { near, far, o: r.o.to_array(), inv: r.inv_d.to_array() }
    }
}

/// Exit distances are scaled by 1 + 2γ(3) so rounding never culls a grazed box.
const EXIT_SCALE: f32 = 1.000_000_8;

/// Slab test of the four children: a bit mask of the boxes overlapping (0, t_max) and their
/// entry distances.
#[cfg(target_arch = "x86_64")]
#[inline(always)]
pub fn hit4(n: &Node4, p: &Prep4, t_max: f32) -> (u32, [f32; 4]) {
    use std::arch::x86_64::*;
    // SAFETY: SSE2 is part of the x86_64 baseline; rows are 16-byte aligned (node align 64).
    unsafe {
        let row = |i: usize| _mm_load_ps(n.b[i].as_ptr());
        let ox = _mm_set1_ps(p.o[0]);
        let oy = _mm_set1_ps(p.o[1]);
        let oz = _mm_set1_ps(p.o[2]);
        let ix = _mm_set1_ps(p.inv[0]);
        let iy = _mm_set1_ps(p.inv[1]);
        let iz = _mm_set1_ps(p.inv[2]);
        let tnx = _mm_mul_ps(_mm_sub_ps(row(p.near[0]), ox), ix);
        let tny = _mm_mul_ps(_mm_sub_ps(row(p.near[1]), oy), iy);
        let tnz = _mm_mul_ps(_mm_sub_ps(row(p.near[2]), oz), iz);
        let tfx = _mm_mul_ps(_mm_sub_ps(row(p.far[0]), ox), ix);
        let tfy = _mm_mul_ps(_mm_sub_ps(row(p.far[1]), oy), iy);
        let tfz = _mm_mul_ps(_mm_sub_ps(row(p.far[2]), oz), iz);
        let tn = _mm_max_ps(_mm_max_ps(tnx, tny), _mm_max_ps(tnz, _mm_setzero_ps()));
        let tf = _mm_mul_ps(_mm_min_ps(_mm_min_ps(tfx, tfy), _mm_min_ps(tfz, _mm_set1_ps(t_max))), _mm_set1_ps(EXIT_SCALE));
        let mask = _mm_movemask_ps(_mm_cmple_ps(tn, tf)) as u32;
        let mut t = [0.0f32; 4];
        _mm_storeu_ps(t.as_mut_ptr(), tn);
        (mask, t)
    }
}

#[cfg(not(target_arch = "x86_64"))]
#[inline(always)]
pub fn hit4(n: &Node4, p: &Prep4, t_max: f32) -> (u32, [f32; 4]) {
    let mut mask = 0;
    let mut t = [0.0f32; 4];
    for i in 0..4 {
        let mut t0 = 0.0f32;
        let mut t1 = t_max;
        for a in 0..3 {
            let tn = (n.b[p.near[a]][i] - p.o[a]) * p.inv[a];
            let tf = (n.b[p.far[a]][i] - p.o[a]) * p.inv[a];
            t0 = if tn > t0 { tn } else { t0 };
            t1 = if tf < t1 { tf } else { t1 };
        }
        t[i] = t0;
        if t0 <= t1 * EXIT_SCALE {
            mask |= 1 << i;
        }
    }
    (mask, t)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::math::vec3;

    #[test]
    fn collapsed_tree_keeps_every_leaf_once() {
        let mut s = 99u32;
        let mut rnd = || {
            s = s.wrapping_mul(1664525).wrapping_add(1013904223);
            (s >> 8) as f32 / (1u32 << 24) as f32
        };
        let bounds: Vec<Bbox3> = (0..5000)
            .map(|_| {
                let c = vec3(rnd(), rnd(), rnd());
                Bbox3 { min: c, max: c + Vec3::splat(0.01) }
            })
            .collect();
        let (bin, order) = super::super::bvh::build(&bounds);
        let wide = collapse(&bin);
        let mut seen = vec![0u32; order.len()];
        let mut stack = vec![0u32];
        while let Some(i) = stack.pop() {
            let n = &wide[i as usize];
            for k in 0..4 {
                match n.child[k] {
                    EMPTY => {}
                    c if c & LEAF != 0 => {
                        for p in (c & !LEAF)..(c & !LEAF) + n.count[k] {
                            seen[p as usize] += 1;
                            let b = &bounds[order[p as usize] as usize];
                            assert!(n.b[0][k] <= b.min.x && n.b[4][k] >= b.max.y, "slot box encloses its primitives");
                        }
                    }
                    c => stack.push(c),
                }
            }
        }
        assert!(seen.iter().all(|&c| c == 1));
        assert!(wide.len() < bin.len() / 2, "about a third of the binary node count");
    }
}
