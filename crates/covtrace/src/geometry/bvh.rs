//! Binned SAH bounding volume hierarchy: parallel top-down build (rayon), flattened depth first
//! into 32-byte nodes (first child right after its parent, second child by index).
use crate::math::{Bbox3, Vec3};

/// A flattened node. Interior: `count == 0`, first child at `self + 1`, second at `offset`.
/// Leaf: primitives `offset .. offset + count` of the leaf-ordered primitive array.
#[derive(Clone, Copy, Debug)]
#[repr(C, align(32))]
pub struct Node {
    pub min: [f32; 3],
    pub offset: u32,
    pub max: [f32; 3],
    pub count: u32,
}

const _: () = assert!(std::mem::size_of::<Node>() == 32);

impl Node {
    #[inline]
    pub fn is_leaf(&self) -> bool {
        self.count != 0
    }
    pub fn bbox(&self) -> Bbox3 {
        Bbox3 { min: Vec3::from_array(self.min), max: Vec3::from_array(self.max) }
    }
}

const BINS: usize = 32;
/// Leaves never hold more than this (unless the depth limit forces it).
pub const MAX_LEAF: usize = 8;
/// Maximum tree depth; traversal stacks are sized from it.
pub const MAX_DEPTH: usize = 60;
const TRAVERSAL_COST: f32 = 1.0;
/// Cost of a full leaf packet (eight primitives tested at once), relative to a node visit.
/// Chosen by measurement (callgrind, render instruction counts; whole packets at cost 1 before):
/// against cost 1 in whole packets, Mitsuba's cbox -7 %, scenes/cornell-box -11 %, a
/// 128x96 Sponza within 0.2 %. Cost 6 gave cbox -11 % but Sponza +0.5 %.
const INTERSECT_COST: f32 = 4.0;
/// The leaf cost of BVHs over at most `SMALL_SCENE` primitives (a room of a few dozen walls and
/// boxes, whose whole tree is one or two 8-wide nodes): against 4, Mitsuba's cbox (38 triangles)
/// -4.9 % render instructions, cornell-box and veach_mi unchanged, cost 8 as 6; on the large scenes
/// 6 costs more (Sponza +0.4 %, matpreview +1.6 %) and 2 too on Sponza (+2.3 %; matpreview -1.5 %).
const INTERSECT_COST_SMALL: f32 = 6.0;
const SMALL_SCENE: usize = 256;
/// Primitives per leaf packet.
pub const BLOCK: u32 = super::packet::LANES as u32;

/// Leaf cost in packets, counted by the lanes used: a packet test costs the same whatever its
/// fill, but rays starting inside an enclosure (a room, a box) hit its large boxes far more often
/// than the surface-area estimate says, so whole-packet counting keeps walls lumped together in
/// leaves that every ray must test.
#[inline]
fn blocks(n: u32) -> f32 {
    n as f32 / BLOCK as f32
}
const PARALLEL_THRESHOLD: usize = 8192;

#[derive(Clone, Copy)]
struct Item {
    bbox: Bbox3,
    centroid: Vec3,
    index: u32,
    /// Intersection cost in lanes of a leaf packet (see `build_weighted`).
    weight: u32,
}

enum BuildNode {
    Leaf { bbox: Bbox3, start: u32, count: u32 },
    Interior { bbox: Bbox3, children: Box<[BuildNode; 2]>, size: u32 },
}

impl BuildNode {
    fn size(&self) -> u32 {
        match self {
            BuildNode::Leaf { .. } => 1,
            BuildNode::Interior { size, .. } => *size,
        }
    }
}

#[derive(Clone, Copy)]
struct Bin {
    bbox: Bbox3,
    count: u32,
    weight: u32,
}

const EMPTY_BIN: Bin = Bin { bbox: Bbox3::EMPTY, count: 0, weight: 0 };

/// Builds a BVH over primitive bounds. Returns the nodes and, for each leaf slot, the index of
/// the input primitive stored there (leaf order). Primitives with invalid bounds are dropped.
pub fn build(bounds: &[Bbox3]) -> (Vec<Node>, Vec<u32>) {
    build_weighted(bounds, &[])
}

/// As `build`, with each primitive's intersection cost in packet lanes (`weights[i]`, 1 when
/// `weights` is empty): a triangle costs one lane of an eight-wide test, a primitive tested on
/// its own (analytic shape, instance) costs a whole packet, `BLOCK`.
pub fn build_weighted(bounds: &[Bbox3], weights: &[u32]) -> (Vec<Node>, Vec<u32>) {
    let mut items: Vec<Item> = bounds
        .iter()
        .enumerate()
        .filter(|(_, b)| b.is_valid() && b.min.is_finite() && b.max.is_finite())
        .map(|(i, b)| Item { bbox: *b, centroid: b.center(), index: i as u32, weight: weights.get(i).copied().unwrap_or(1) })
        .collect();
    if items.is_empty() {
        return (Vec::new(), Vec::new());
    }
    let cost = if items.len() <= SMALL_SCENE { INTERSECT_COST_SMALL } else { INTERSECT_COST };
    let root = build_rec(&mut items, 0, 0, cost);
    let mut nodes = Vec::with_capacity(root.size() as usize);
    flatten(&root, &mut nodes);
    let order = items.iter().map(|it| it.index).collect();
    (nodes, order)
}

fn flatten(n: &BuildNode, out: &mut Vec<Node>) {
    match n {
        BuildNode::Leaf { bbox, start, count } => {
            out.push(Node { min: bbox.min.to_array(), offset: *start, max: bbox.max.to_array(), count: *count })
        }
        BuildNode::Interior { bbox, children, .. } => {
            let me = out.len();
            out.push(Node { min: bbox.min.to_array(), offset: 0, max: bbox.max.to_array(), count: 0 });
            flatten(&children[0], out);
            out[me].offset = out.len() as u32;
            flatten(&children[1], out);
        }
    }
}

fn bounds_of(items: &[Item]) -> (Bbox3, Bbox3) {
    let fold = |items: &[Item]| {
        let mut b = Bbox3::EMPTY;
        let mut c = Bbox3::EMPTY;
        for it in items {
            b = b.union(&it.bbox);
            c.expand(it.centroid);
        }
        (b, c)
    };
    if items.len() > 4 * PARALLEL_THRESHOLD {
        use rayon::prelude::*;
        items.par_chunks(PARALLEL_THRESHOLD).map(fold).reduce(
            || (Bbox3::EMPTY, Bbox3::EMPTY),
            |a, b| (a.0.union(&b.0), a.1.union(&b.1)),
        )
    } else {
        fold(items)
    }
}

#[inline]
fn bin_of(c: f32, lo: f32, scale: f32) -> usize {
    (((c - lo) * scale) as usize).min(BINS - 1)
}

fn fill_bins(items: &[Item], cb: &Bbox3) -> [[Bin; BINS]; 3] {
    let ext = cb.extent();
    let scale: [f32; 3] = std::array::from_fn(|a| if ext[a] > 0.0 { BINS as f32 / ext[a] } else { 0.0 });
    let fill = |items: &[Item]| {
        let mut bins = [[EMPTY_BIN; BINS]; 3];
        for it in items {
            for a in 0..3 {
                let b = &mut bins[a][bin_of(it.centroid[a], cb.min[a], scale[a])];
                b.count += 1;
                b.weight += it.weight;
                b.bbox = b.bbox.union(&it.bbox);
            }
        }
        bins
    };
    if items.len() > 4 * PARALLEL_THRESHOLD {
        use rayon::prelude::*;
        items.par_chunks(PARALLEL_THRESHOLD).map(fill).reduce(
            || [[EMPTY_BIN; BINS]; 3],
            |mut a, b| {
                for ax in 0..3 {
                    for i in 0..BINS {
                        a[ax][i].count += b[ax][i].count;
                        a[ax][i].weight += b[ax][i].weight;
                        a[ax][i].bbox = a[ax][i].bbox.union(&b[ax][i].bbox);
                    }
                }
                a
            },
        )
    } else {
        fill(items)
    }
}

/// In-place partition; returns the number of items for which `left` holds (moved to the front).
fn partition(items: &mut [Item], left: impl Fn(&Item) -> bool) -> usize {
    let mut i = 0;
    let mut j = items.len();
    while i < j {
        if left(&items[i]) {
            i += 1;
        } else {
            j -= 1;
            items.swap(i, j);
        }
    }
    i
}

fn build_rec(items: &mut [Item], start: u32, depth: usize, cost: f32) -> BuildNode {
    let n = items.len();
    let (bbox, cb) = bounds_of(items);
    let leaf = BuildNode::Leaf { bbox, start, count: n as u32 };
    if n == 1 || depth >= MAX_DEPTH {
        return leaf;
    }
    let ext = cb.extent();
    let mut mid = 0;
    if ext.max_component() > 0.0 {
        let bins = fill_bins(items, &cb);
        // Best split over all axes: sweep right-to-left for suffix areas, then left-to-right.
        let mut best = (f32::INFINITY, 0usize, 0usize);
        for (a, bins) in bins.iter().enumerate() {
            if !(ext[a] > 0.0) {
                continue;
            }
            let mut right_area = [0.0f32; BINS];
            let mut right_count = [0u32; BINS];
            let mut right_weight = [0u32; BINS];
            let mut acc = Bbox3::EMPTY;
            let (mut cnt, mut wt) = (0, 0);
            for i in (1..BINS).rev() {
                acc = acc.union(&bins[i].bbox);
                cnt += bins[i].count;
                wt += bins[i].weight;
                right_area[i] = acc.surface_area();
                right_count[i] = cnt;
                right_weight[i] = wt;
            }
            let mut acc = Bbox3::EMPTY;
            let (mut cnt, mut wt) = (0, 0);
            for i in 1..BINS {
                acc = acc.union(&bins[i - 1].bbox);
                cnt += bins[i - 1].count;
                wt += bins[i - 1].weight;
                if cnt == 0 || right_count[i] == 0 {
                    continue;
                }
                let cost = acc.surface_area() * blocks(wt) + right_area[i] * blocks(right_weight[i]);
                if cost < best.0 {
                    best = (cost, a, i);
                }
            }
        }
        if best.0.is_finite() {
            let area = bbox.surface_area();
            let split_cost = TRAVERSAL_COST + cost * best.0 / area.max(f32::MIN_POSITIVE);
            let leaf_cost = cost * blocks(items.iter().map(|it| it.weight).sum());
            if n <= MAX_LEAF && leaf_cost <= split_cost {
                return leaf;
            }
            let (a, split) = (best.1, best.2);
            let lo = cb.min[a];
            let scale = BINS as f32 / ext[a];
            mid = partition(items, |it| bin_of(it.centroid[a], lo, scale) < split);
        }
    }
    if mid == 0 || mid == n {
        // All centroids coincide (or binning degenerated): split in object order.
        if n <= MAX_LEAF {
            return leaf;
        }
        mid = n / 2;
    }
    let (l, r) = items.split_at_mut(mid);
    let (a, b) = if n > PARALLEL_THRESHOLD {
        rayon::join(|| build_rec(l, start, depth + 1, cost), || build_rec(r, start + mid as u32, depth + 1, cost))
    } else {
        (build_rec(l, start, depth + 1, cost), build_rec(r, start + mid as u32, depth + 1, cost))
    };
    let size = 1 + a.size() + b.size();
    BuildNode::Interior { bbox, children: Box::new([a, b]), size }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::math::vec3;

    fn check(nodes: &[Node], order: &[u32], bounds: &[Bbox3], i: usize, depth: usize, seen: &mut [bool]) {
        let n = &nodes[i];
        assert!(depth <= MAX_DEPTH);
        if n.is_leaf() {
            for k in n.offset..n.offset + n.count {
                let p = order[k as usize] as usize;
                assert!(!seen[p], "primitive stored twice");
                seen[p] = true;
                let b = &bounds[p];
                assert!(n.bbox().contains(b.min) && n.bbox().contains(b.max), "leaf bounds enclose primitive");
            }
        } else {
            for c in [i + 1, n.offset as usize] {
                let cb = nodes[c].bbox();
                assert!(n.bbox().contains(cb.min) && n.bbox().contains(cb.max), "child inside parent");
                check(nodes, order, bounds, c, depth + 1, seen);
            }
        }
    }

    #[test]
    fn every_primitive_in_exactly_one_enclosing_leaf() {
        let mut s = 12345u32;
        let mut rnd = || {
            s = s.wrapping_mul(1664525).wrapping_add(1013904223);
            (s >> 8) as f32 / (1u32 << 24) as f32
        };
        let mut bounds: Vec<Bbox3> = (0..20000)
            .map(|_| {
                let c = vec3(rnd(), rnd(), rnd()) * 10.0;
                let e = vec3(rnd(), rnd(), rnd()) * 0.1;
                Bbox3 { min: c - e, max: c + e }
            })
            .collect();
        // Many identical boxes force the object-order fallback.
        bounds.extend(std::iter::repeat(Bbox3 { min: Vec3::ZERO, max: Vec3::ONE }).take(100));
        let (nodes, order) = build(&bounds);
        assert_eq!(order.len(), bounds.len());
        let mut seen = vec![false; bounds.len()];
        check(&nodes, &order, &bounds, 0, 0, &mut seen);
        assert!(seen.iter().all(|&s| s));
        assert!(nodes.iter().all(|n| n.count as usize <= MAX_LEAF));
    }
}
