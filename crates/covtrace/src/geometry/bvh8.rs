//! 8-wide BVH collapsed from the binary SAH tree, with the eight child boxes stored as
//! structure-of-arrays so that one AVX slab test (or two SSE ones) checks all of them.
use super::bvh::Node;
use super::triangle::RayPrep;
use crate::math::{Bbox3, Vec3};

/// `child[i]`: an interior node index, `LEAF | first primitive` (with `count[i]` primitives), or
/// `EMPTY` (its box is inverted so it never hits).
pub const LEAF: u32 = 0x8000_0000;
pub const EMPTY: u32 = u32::MAX;

/// Children per node.
pub const W: usize = 8;

/// Bounds rows: min x, min y, min z, max x, max y, max z; each row holds the W children.
#[derive(Clone, Copy, Debug)]
#[repr(C, align(64))]
pub struct Node8 {
    pub b: [[f32; W]; 6],
    pub child: [u32; W],
    pub count: [u32; W],
}

const _: () = assert!(std::mem::size_of::<Node8>() == 256);

impl Node8 {
    const EMPTY_NODE: Node8 = Node8 {
        b: [[f32::INFINITY; W], [f32::INFINITY; W], [f32::INFINITY; W], [f32::NEG_INFINITY; W], [f32::NEG_INFINITY; W], [f32::NEG_INFINITY; W]],
        child: [EMPTY; W],
        count: [0; W],
    };
    pub fn bbox(&self) -> Bbox3 {
        let mut r = Bbox3::EMPTY;
        for i in 0..W {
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

/// Collapses a binary BVH (as built by `bvh::build`) into 8-wide nodes, root first. Interior
/// subtrees of at most one packet whose leaf-order range `flat(first, count)` accepts become leaves.
pub fn collapse(bin: &[Node], flat: &dyn Fn(u32, u32) -> bool) -> Vec<Node8> {
    let mut out = Vec::with_capacity(bin.len() / 2 + 1);
    if bin.is_empty() {
        return out;
    }
    if bin[0].is_leaf() {
        let mut n = Node8::EMPTY_NODE;
        set_slot(&mut n, 0, &bin[0]);
        n.child[0] = LEAF | bin[0].offset;
        n.count[0] = bin[0].count;
        out.push(n);
    } else {
        collapse_rec(bin, 0, flat, &mut out);
    }
    out
}

fn set_slot(n: &mut Node8, s: usize, b: &Node) {
    for a in 0..3 {
        n.b[a][s] = b.min[a];
        n.b[a + 3][s] = b.max[a];
    }
}

fn collapse_rec(bin: &[Node], i: usize, flat: &dyn Fn(u32, u32) -> bool, out: &mut Vec<Node8>) -> u32 {
    let me = out.len();
    out.push(Node8::EMPTY_NODE);
    let mut kids = vec![i + 1, bin[i].offset as usize];
    // Open the largest interior child until W children are reached.
    while kids.len() < W {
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
    let mut node = Node8::EMPTY_NODE;
    for (s, &c) in kids.iter().enumerate() {
        set_slot(&mut node, s, &bin[c]);
        if bin[c].is_leaf() {
            node.child[s] = LEAF | bin[c].offset;
            node.count[s] = bin[c].count;
        } else if let Some((first, count)) = small_subtree(bin, c).filter(|&(f, n)| flat(f, n)) {
            node.child[s] = LEAF | first;
            node.count[s] = count;
        } else {
            node.child[s] = collapse_rec(bin, c, flat, out);
        }
    }
    out[me] = node;
    me as u32
}

/// The leaf-order range (first, count) of an interior node's subtree if it holds at most one
/// packet of primitives: it becomes one leaf, since a node of its own (36 % of Sponza's nodes
/// were such two-leaf nodes) costs a box test and a cache-line fetch more than testing the packet.
fn small_subtree(bin: &[Node], i: usize) -> Option<(u32, u32)> {
    fn count(bin: &[Node], i: usize, budget: u32) -> Option<u32> {
        let n = &bin[i];
        if n.is_leaf() {
            return (n.count <= budget).then_some(n.count);
        }
        let a = count(bin, i + 1, budget)?;
        Some(a + count(bin, n.offset as usize, budget - a)?)
    }
    let total = count(bin, i, super::bvh::BLOCK)?;
    // Subtrees are contiguous in leaf order, starting at their leftmost leaf.
    let mut j = i;
    while !bin[j].is_leaf() {
        j += 1;
    }
    Some((bin[j].offset, total))
}

/// Per-ray constants for the 8-wide slab test: near/far row per axis and broadcast values.
#[derive(Clone, Copy)]
pub struct Prep8 {
    near: [usize; 3],
    far: [usize; 3],
    o: [f32; 3],
    inv: [f32; 3],
}

impl Prep8 {
    #[inline(always)]
    pub fn new(r: &RayPrep) -> Prep8 {
        let near = std::array::from_fn(|a| if r.neg[a] { a + 3 } else { a });
        let far = std::array::from_fn(|a| if r.neg[a] { a } else { a + 3 });
        Prep8 { near, far, o: r.o.to_array(), inv: r.inv_d.to_array() }
    }
}

/// Exit distances are scaled by 1 + 2γ(3) so rounding never culls a grazed box.
const EXIT_SCALE: f32 = 1.000_000_8;

/// Slab test of the eight children: a bit mask of the boxes overlapping (0, t_max) and their
/// entry distances. With AVX, one 8-wide pass.
///
/// Not a `target_feature` function so that it inlines (with its intrinsics) into the
/// AVX2-compiled traversal; called elsewhere, the intrinsics stay calls but remain correct.
///
/// # Safety
/// The CPU must support AVX.
#[cfg(target_arch = "x86_64")]
#[inline(always)]
pub unsafe fn hit8_avx(n: &Node8, p: &Prep8, t_max: f32) -> (u32, [f32; W]) {
    use std::arch::x86_64::*;
    // Rows are 32-byte aligned (node align 64, rows of 32 bytes).
    // A macro, not a closure: closures are compiled without AVX and may not inline the intrinsic.
    macro_rules! row {
        ($i:expr) => {
            _mm256_load_ps(n.b[$i].as_ptr())
        };
    }
    let ox = _mm256_set1_ps(p.o[0]);
    let oy = _mm256_set1_ps(p.o[1]);
    let oz = _mm256_set1_ps(p.o[2]);
    let ix = _mm256_set1_ps(p.inv[0]);
    let iy = _mm256_set1_ps(p.inv[1]);
    let iz = _mm256_set1_ps(p.inv[2]);
    let tnx = _mm256_mul_ps(_mm256_sub_ps(row!(p.near[0]), ox), ix);
    let tny = _mm256_mul_ps(_mm256_sub_ps(row!(p.near[1]), oy), iy);
    let tnz = _mm256_mul_ps(_mm256_sub_ps(row!(p.near[2]), oz), iz);
    let tfx = _mm256_mul_ps(_mm256_sub_ps(row!(p.far[0]), ox), ix);
    let tfy = _mm256_mul_ps(_mm256_sub_ps(row!(p.far[1]), oy), iy);
    let tfz = _mm256_mul_ps(_mm256_sub_ps(row!(p.far[2]), oz), iz);
    let tn = _mm256_max_ps(_mm256_max_ps(tnx, tny), _mm256_max_ps(tnz, _mm256_setzero_ps()));
    let tf = _mm256_mul_ps(
        _mm256_min_ps(_mm256_min_ps(tfx, tfy), _mm256_min_ps(tfz, _mm256_set1_ps(t_max))),
        _mm256_set1_ps(EXIT_SCALE),
    );
    let mask = _mm256_movemask_ps(_mm256_cmp_ps::<_CMP_LE_OQ>(tn, tf)) as u32;
    let mut t = [0.0f32; W];
    _mm256_storeu_ps(t.as_mut_ptr(), tn);
    (mask, t)
}

/// The same test as two 4-wide SSE passes (x86_64 baseline).
#[cfg(target_arch = "x86_64")]
#[inline(always)]
pub fn hit8_sse(n: &Node8, p: &Prep8, t_max: f32) -> (u32, [f32; W]) {
    use std::arch::x86_64::*;
    let mut mask = 0;
    let mut t = [0.0f32; W];
    // SAFETY: SSE2 is part of the x86_64 baseline; half rows are 16-byte aligned.
    unsafe {
        let ox = _mm_set1_ps(p.o[0]);
        let oy = _mm_set1_ps(p.o[1]);
        let oz = _mm_set1_ps(p.o[2]);
        let ix = _mm_set1_ps(p.inv[0]);
        let iy = _mm_set1_ps(p.inv[1]);
        let iz = _mm_set1_ps(p.inv[2]);
        for h in 0..2 {
            let row = |i: usize| _mm_load_ps(n.b[i].as_ptr().add(4 * h));
            let tnx = _mm_mul_ps(_mm_sub_ps(row(p.near[0]), ox), ix);
            let tny = _mm_mul_ps(_mm_sub_ps(row(p.near[1]), oy), iy);
            let tnz = _mm_mul_ps(_mm_sub_ps(row(p.near[2]), oz), iz);
            let tfx = _mm_mul_ps(_mm_sub_ps(row(p.far[0]), ox), ix);
            let tfy = _mm_mul_ps(_mm_sub_ps(row(p.far[1]), oy), iy);
            let tfz = _mm_mul_ps(_mm_sub_ps(row(p.far[2]), oz), iz);
            let tn = _mm_max_ps(_mm_max_ps(tnx, tny), _mm_max_ps(tnz, _mm_setzero_ps()));
            let tf =
                _mm_mul_ps(_mm_min_ps(_mm_min_ps(tfx, tfy), _mm_min_ps(tfz, _mm_set1_ps(t_max))), _mm_set1_ps(EXIT_SCALE));
            mask |= (_mm_movemask_ps(_mm_cmple_ps(tn, tf)) as u32) << (4 * h);
            _mm_storeu_ps(t.as_mut_ptr().add(4 * h), tn);
        }
    }
    (mask, t)
}

/// Portable version of the slab test.
#[inline(always)]
pub fn hit8_scalar(n: &Node8, p: &Prep8, t_max: f32) -> (u32, [f32; W]) {
    let mut mask = 0;
    let mut t = [0.0f32; W];
    for i in 0..W {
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
    fn collapsed_tree_keeps_every_leaf_once_and_box_tests_agree() {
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
        let wide = collapse(&bin, &|_, _| true);
        let mut seen = vec![0u32; order.len()];
        let mut stack = vec![0u32];
        while let Some(i) = stack.pop() {
            let n = &wide[i as usize];
            for k in 0..W {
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
        assert!(wide.len() < bin.len() / 4, "about a seventh of the binary node count");
        // The SIMD box tests agree with the portable one, including axis-parallel rays.
        for i in 0..2000 {
            let o = vec3(rnd(), rnd(), rnd()) * 1.2 - Vec3::splat(0.1);
            let mut d = vec3(rnd(), rnd(), rnd()) - Vec3::splat(0.5);
            if i % 5 == 0 {
                d.y = 0.0;
            }
            let p = Prep8::new(&RayPrep::new(o, d));
            for n in wide.iter().take(50) {
                let want = hit8_scalar(n, &p, 2.0);
                #[cfg(target_arch = "x86_64")]
                {
                    let sse = hit8_sse(n, &p, 2.0);
                    assert_eq!(sse.0, want.0);
                    if std::is_x86_feature_detected!("avx") {
                        // SAFETY: AVX checked above.
                        let avx = unsafe { hit8_avx(n, &p, 2.0) };
                        assert_eq!(avx.0, want.0);
                    }
                }
                let _ = want;
            }
        }
    }
}
