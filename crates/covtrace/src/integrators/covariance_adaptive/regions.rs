//! Occlusion boundaries of the camera segment. The covariance of a pixel describes the light field
//! around its own light paths; where a silhouette separates two surfaces in the image, the occlusion of
//! the last segment is only seen through the occlusion grid, whose voxels are far coarser than a pixel
//! (§5.1.4: the grid "over-estimates" or misses occlusion). The camera segment's occluders are known
//! exactly from the primary hits, so covtrace labels the image into regions of continuous visible surface
//! and the gather (eq. 5.8) never mixes samples across a boundary: a window of the image-space occlusion
//! operator applied exactly, as a hard window, instead of its Gaussian model.
//!
//! Two 4-neighbour pixels are continuous when their central rays (pixel centre, lens centre, mid-shutter)
//! both miss, or hit the same shape (and instance) at points whose chord lies within 30° of both
//! geometric tangent planes (a smooth surface sampled a pixel apart; a jump in depth along the same
//! shape, i.e. self-occlusion, makes the chord steep).
//!
//! The window is hard only where the boundary is the same for every ray of the pixel. Where the pixel
//! centre sees different surfaces over the shutter (a spinning rotor), the pixel integrates over the
//! moving boundary and the image there is the edge blurred by the motion (band-limited, as the 5D
//! covariance pre-integrated over the shutter describes, eq. 5.3): such "moving" pixels form regions of
//! their own (connected moving pixels) and are not isolated; the filter and its consistency check
//! (`gather`) apply. With a label per central ray, half of the helicopter's rotor pixels were regions of
//! one pixel (their own mean: no filtering). Pixels defocused by the lens are not merged so: on snooker
//! the defocused silhouettes then kept filters as wide as the cloth's, which the check let through
//! (bias² of its edge pixels 6e-5 → 1.0e-3 at equal samples).
//!
//! Moving pixels are joined by the still surface behind the moving shapes (the central ray continued
//! through them, [`behind_of`]), as still pixels by theirs: the body's silhouette seen through the
//! helicopter's rotor disc is a still edge, sharp in every sample, and one region spanning it put 56 % of the
//! rotor's bias² into the 5 % of its pixels next to the edge (256 uniform spp, `bench/regions/README.md`,
//! session 14).
//!
//! A pixel next to another region is isolated (see [`isolate_boundaries`]) only when its own footprint
//! may hold the boundary: rays near its border (or over the lens) not continuous with its central ray.
//! Where the boundary lies in the neighbour, the pixel's samples are of one surface and it gathers its
//! region's as any other pixel. An isolated pixel can instead be split into the surfaces of its neighbour
//! regions ([`EdgeClasses`], `split_edges`): its samples are labelled with the region their primary hit is
//! continuous with, and the gather estimates each class from that region.
use crate::integrators::RayStats;
use crate::math::vec2;
use crate::scene::Scene;
use crate::sensors::SensorRay;
use rayon::prelude::*;

/// Chord slope limit: `|n · d| ≤ SIN_MAX_SLOPE |d|` (sin 30°).
const SIN_MAX_SLOPE: f32 = 0.5;

#[derive(Clone, Copy, Debug)]
struct Primary {
    shape: u32,
    instance: u32,
    p: crate::math::Vec3,
    ng: crate::math::Vec3,
}

fn continuous(a: &Option<Primary>, b: &Option<Primary>) -> bool {
    match (a, b) {
        (None, None) => true,
        (Some(a), Some(b)) => {
            if a.shape != b.shape || a.instance != b.instance {
                return false;
            }
            let d = b.p - a.p;
            let len = d.length();
            len == 0.0 || (a.ng.dot(d).abs() <= SIN_MAX_SLOPE * len && b.ng.dot(d).abs() <= SIN_MAX_SLOPE * len)
        }
        _ => false,
    }
}

fn find(parent: &mut [u32], mut i: u32) -> u32 {
    while parent[i as usize] != i {
        let g = parent[parent[i as usize] as usize];
        parent[i as usize] = g;
        i = g;
    }
    i
}

/// Region label per crop pixel (row-major): pixels with equal labels are connected through continuous
/// neighbours. Labels are the smallest pixel index of the region.
pub fn primary_regions(scene: &Scene) -> Vec<u32> {
    regions_and_edges(scene, false, false).0
}

/// [`primary_regions`] and the classes of its isolated pixels ([`EdgeClasses`]).
pub fn primary_regions_and_edges(scene: &Scene) -> (Vec<u32>, EdgeClasses) {
    regions_and_edges(scene, true, false)
}

/// Whether region label `label` (of an image of `n` pixels) is an isolated pixel that gathers across regions
/// (`gather_isolated`): label `2n + i` instead of `n + i` (see [`regions_and_edges`]).
pub fn gathers_across(label: u32, n: usize) -> bool {
    label as usize >= 2 * n
}

/// The regions, and with `split` the classes of the isolated pixels (else none: their coverage rays cost). With
/// `across` the isolated pixels are labelled `2n + i` ([`gathers_across`]): the gather takes every region's pixels
/// for them, its consistency check choosing how narrow (`gather::consistency_levels`), instead of their own mean.
pub fn regions_and_edges(scene: &Scene, split: bool, across: bool) -> (Vec<u32>, EdgeClasses) {
    let film = &scene.film;
    let [w, h] = film.crop_size;
    let hits: Vec<(Option<Primary>, Footprint)> = (0..h)
        .into_par_iter()
        .flat_map_iter(|y| {
            (0..w).map(move |x| {
                let at = |dx: f32, dy: f32, lens: [f32; 2], t: f32| primary_at(scene, [x, y], [dx, dy], lens, t);
                let centre = at(0.5, 0.5, [0.5, 0.5], 0.5);
                let id = |p: &Option<Primary>| p.map(|p| (p.shape, p.instance));
                let moving = SHUTTER.iter().any(|&t| id(&at(0.5, 0.5, [0.5, 0.5], t)) != id(&centre));
                if moving {
                    // Joined by the still surface behind; never isolated (below), so no footprint rays.
                    return (behind_at(scene, [x, y], [0.5, 0.5], [0.5, 0.5], 0.5), Footprint { moving, defocused: false, mixed: false });
                }
                let fp = Footprint {
                    moving,
                    defocused: LENS.iter().any(|&l| id(&at(0.5, 0.5, l, 0.5)) != id(&centre)),
                    mixed: AREA.iter().any(|&(dx, dy)| !continuous(&at(dx, dy, [0.5, 0.5], 0.5), &centre)),
                };
                (centre, fp)
            })
        })
        .collect();
    let moving: Vec<bool> = hits.iter().map(|h| h.1.moving).collect();
    // Moving pixels' hits are the surfaces behind the moving shapes: the same rule joins them.
    let labels = label(w, h, |i, j| moving[i] == moving[j] && continuous(&hits[i].0, &hits[j].0));
    // Isolated: a pixel next to another region (the boundary lies between the two centres) unless its own
    // footprint (its area, its lens) shows one surface only, i.e. the boundary lies in the neighbour. Moving
    // pixels are kept: isolating those whose footprint holds an edge of the surfaces behind gave the rotor
    // the same error at equal samples (less bias², more variance; session 14).
    let keep: Vec<bool> = hits.iter().map(|(_, f)| f.moving || !(f.mixed || f.defocused)).collect();
    let mut labels = isolate_sharp_boundaries(w, &labels, &keep);
    if across {
        let n = labels.len() as u32;
        labels.iter_mut().filter(|l| **l >= n).for_each(|l| *l += n);
    }
    if !split {
        return (labels, EdgeClasses::default());
    }
    let central: Vec<Option<Primary>> = hits.iter().map(|h| h.0).collect();
    let edges = EdgeClasses::new(scene, &labels, &moving, central);
    (labels, edges)
}

/// The visible surface at `(dx, dy)` in crop pixel `px` through lens position `lens` at shutter fraction `t`.
fn primary_at(scene: &Scene, px: [u32; 2], d: [f32; 2], lens: [f32; 2], t: f32) -> Option<Primary> {
    let film = &scene.film;
    let pos = vec2((film.crop_offset[0] + px[0]) as f32 + d[0], (film.crop_offset[1] + px[1]) as f32 + d[1]);
    let sr = scene.sensor.sample_ray(pos, vec2(lens[0], lens[1]), scene.sensor.sample_time(t));
    primary_of(scene, &sr)
}

fn primary_of(scene: &Scene, sr: &SensorRay) -> Option<Primary> {
    scene.intersect(&sr.ray, sr.t_min, &mut RayStats::default()).map(|si| Primary { shape: si.shape, instance: si.instance, p: si.p, ng: si.ng })
}

/// [`primary_at`] with the ray continued through moving shapes ([`behind_of`]).
fn behind_at(scene: &Scene, px: [u32; 2], d: [f32; 2], lens: [f32; 2], t: f32) -> Option<Primary> {
    let film = &scene.film;
    let pos = vec2((film.crop_offset[0] + px[0]) as f32 + d[0], (film.crop_offset[1] + px[1]) as f32 + d[1]);
    behind_of(scene, &scene.sensor.sample_ray(pos, vec2(lens[0], lens[1]), scene.sensor.sample_time(t)))
}

/// Most moving surfaces [`behind_of`] passes through (beyond them: no surface).
const MAX_MOVING_LAYERS: usize = 16;

/// The first surface along `sr` that does not move over the shutter: the ray continues through the hits of
/// shapes (or instances) with an animated transform.
fn behind_of(scene: &Scene, sr: &SensorRay) -> Option<Primary> {
    let (open, close) = scene.geometry.shutter();
    let mut ray = sr.ray;
    let mut t_min = sr.t_min;
    for _ in 0..MAX_MOVING_LAYERS {
        let si = scene.intersect(&ray, t_min, &mut RayStats::default())?;
        let g = &scene.geometry;
        let animated = g.shape(si.shape).to_world.is_animated() || g.instances().get(si.instance as usize).is_some_and(|(_, xf)| xf.is_animated());
        if !(close > open && animated) {
            return Some(Primary { shape: si.shape, instance: si.instance, p: si.p, ng: si.ng });
        }
        ray = crate::math::Ray::new(si.spawn_origin(ray.d), ray.d, ray.time);
        t_min = 0.0;
    }
    None
}

/// Most classes an isolated pixel splits into: class 0, the rest (surfaces no neighbour region shows), and
/// one per distinct region among its 8 neighbours.
pub const MAX_CLASSES: usize = 9;
/// Coverage rays per isolated pixel: 16 × 16 strata of its area, each jittered, with its own lens position and
/// shutter time.
pub const COVERAGE_RAYS: u32 = 256;

/// The surfaces an isolated pixel (a still edge crosses its footprint: see [`isolate_sharp_boundaries`]) is
/// split into for the gather. A sample of such a pixel belongs to class c ≥ 1 when its primary hit is
/// continuous (as two neighbouring pixels' central hits, [`continuous`]) with the central hit of a neighbour
/// in region `region[c]` that is neither isolated nor moving (4-neighbours tried first), else to class 0. The
/// gather estimates each class from that region's pixels (and from other isolated pixels' samples of the same
/// region) with the filter of a neighbour in it, and weighs the classes by the pixel's coverage
/// (`gather::reconstruct_with_edges`).
#[derive(Clone, Debug, Default)]
pub struct EdgeClasses {
    /// Per crop pixel: index into `pixels`, or `u32::MAX`.
    index: Vec<u32>,
    pub pixels: Vec<EdgePixel>,
    central: Vec<Option<Primary>>,
}

/// One isolated pixel's classes (see [`EdgeClasses`]).
#[derive(Clone, Copy, Debug)]
pub struct EdgePixel {
    /// Its crop pixel index.
    pub pixel: u32,
    /// Classes `1..classes`: the region standing for it and the neighbour whose filter it uses (class 0: unused).
    pub region: [u32; MAX_CLASSES],
    pub filter_pixel: [u32; MAX_CLASSES],
    pub classes: u8,
    /// Coverage rays ([`COVERAGE_RAYS`]) per class.
    pub coverage: [u16; MAX_CLASSES],
    /// Candidate neighbours and their classes, 4-neighbours first.
    neighbours: [(u32, u8); 8],
    candidates: u8,
}

impl EdgeClasses {
    /// Classes of every isolated pixel (label ≥ w·h) that is not moving and has a neighbour neither isolated nor moving.
    fn new(scene: &Scene, labels: &[u32], moving: &[bool], central: Vec<Option<Primary>>) -> EdgeClasses {
        let [w, h] = scene.film.crop_size;
        let (w, h) = (w as usize, h as usize);
        let n = w * h;
        let mut index = vec![u32::MAX; n];
        let mut pixels = Vec::new();
        for i in 0..n {
            // A moving pixel's samples also hold the moving surfaces: it is not split.
            if (labels[i] as usize) < n || moving[i] {
                continue;
            }
            let (x, y) = ((i % w) as i64, (i / w) as i64);
            let mut e = EdgePixel {
                pixel: i as u32,
                region: [u32::MAX; MAX_CLASSES],
                filter_pixel: [u32::MAX; MAX_CLASSES],
                classes: 1,
                coverage: [0; MAX_CLASSES],
                neighbours: [(0, 0); 8],
                candidates: 0,
            };
            const ORDER: [(i64, i64); 8] = [(-1, 0), (1, 0), (0, -1), (0, 1), (-1, -1), (1, -1), (-1, 1), (1, 1)];
            for (dx, dy) in ORDER {
                let (xx, yy) = (x + dx, y + dy);
                if xx < 0 || yy < 0 || xx >= w as i64 || yy >= h as i64 {
                    continue;
                }
                let j = yy as usize * w + xx as usize;
                if labels[j] as usize >= n || moving[j] {
                    continue;
                }
                let c = match (1..e.classes as usize).find(|&c| e.region[c] == labels[j]) {
                    Some(c) => c,
                    None => {
                        let c = e.classes as usize;
                        e.region[c] = labels[j];
                        e.filter_pixel[c] = j as u32;
                        e.classes += 1;
                        c
                    }
                };
                e.neighbours[e.candidates as usize] = (j as u32, c as u8);
                e.candidates += 1;
            }
            if e.candidates > 0 {
                index[i] = pixels.len() as u32;
                pixels.push(e);
            }
        }
        let mut edges = EdgeClasses { index, pixels, central };
        let covered: Vec<[u16; MAX_CLASSES]> = edges.pixels.par_iter().map(|e| edges.coverage(scene, e)).collect();
        for (e, c) in edges.pixels.iter_mut().zip(covered) {
            e.coverage = c;
        }
        edges
    }

    /// Pixel `i`'s classes, if it is split.
    pub fn edge(&self, i: usize) -> Option<&EdgePixel> {
        match self.index.get(i) {
            Some(&k) if k != u32::MAX => Some(&self.pixels[k as usize]),
            _ => None,
        }
    }

    /// Pixel `i`'s position in [`Self::pixels`], if it is split.
    pub fn slot(&self, i: usize) -> Option<usize> {
        match self.index.get(i) {
            Some(&k) if k != u32::MAX => Some(k as usize),
            _ => None,
        }
    }

    pub fn is_empty(&self) -> bool {
        self.pixels.is_empty()
    }

    /// The class of a sample of `e`'s pixel taken along `ray` (one more intersection).
    pub fn class_of_ray(&self, scene: &Scene, e: &EdgePixel, ray: &SensorRay) -> u16 {
        self.class_of(e, &primary_of(scene, ray))
    }

    fn class_of(&self, e: &EdgePixel, hit: &Option<Primary>) -> u16 {
        e.neighbours[..e.candidates as usize].iter().find(|(j, _)| continuous(hit, &self.central[*j as usize])).map_or(0, |&(_, c)| c as u16)
    }

    /// Coverage rays per class of `e`'s pixel (deterministic: jitter from a hash of the pixel and stratum).
    fn coverage(&self, scene: &Scene, e: &EdgePixel) -> [u16; MAX_CLASSES] {
        let w = scene.film.crop_size[0];
        let px = [e.pixel % w, e.pixel / w];
        let side = (COVERAGE_RAYS as f32).sqrt() as u32;
        let mut out = [0u16; MAX_CLASSES];
        for k in 0..side * side {
            let mut s = (e.pixel as u64) << 32 | k as u64;
            let mut u = || {
                s = s.wrapping_add(0x9E37_79B9_7F4A_7C15);
                let mut z = s;
                z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
                z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
                ((z ^ (z >> 31)) >> 40) as f32 / (1u64 << 24) as f32
            };
            let d = [((k % side) as f32 + u()) / side as f32, ((k / side) as f32 + u()) / side as f32];
            let (lens, t) = ([u(), u()], u());
            out[self.class_of(e, &primary_at(scene, px, d, lens, t)) as usize] += 1;
        }
        out
    }
}

/// What the rays of a pixel besides its central one show: its visible surface changes over the shutter
/// (`moving`), over the lens (`defocused`), or across its area (`mixed`: a ray near its border not
/// continuous with the central one).
#[derive(Clone, Copy)]
struct Footprint {
    moving: bool,
    defocused: bool,
    mixed: bool,
}

/// Shutter samples (lens centre, pixel centre) besides the central mid-shutter one.
const SHUTTER: [f32; 4] = [0.0, 0.25, 0.75, 1.0];
/// Lens samples near the rim (mid-shutter, pixel centre).
const LENS: [[f32; 2]; 4] = [[0.95, 0.5], [0.05, 0.5], [0.5, 0.95], [0.5, 0.05]];
/// Pixel positions (lens centre, mid-shutter) near the border and corners of the pixel.
const AREA: [(f32, f32); 8] = [(0.02, 0.02), (0.5, 0.02), (0.98, 0.02), (0.02, 0.5), (0.98, 0.5), (0.02, 0.98), (0.5, 0.98), (0.98, 0.98)];

/// Pixels with an 8-neighbour in another region may be crossed by the boundary (an occlusion edge inside
/// the pixel: unbounded frequency), so each becomes a region of its own (label `w·h + index`): its value
/// is the mean of its own samples, and its mixed samples stay out of its neighbours' gathers. Diagonal
/// neighbours count: a silhouette's corner can enter a pixel whose four edge neighbours all lie on its
/// side, and that pixel's mixed samples would otherwise feed its neighbours' gathers (and variance).
pub fn isolate_boundaries(w: u32, labels: &[u32]) -> Vec<u32> {
    isolate_sharp_boundaries(w, labels, &vec![false; labels.len()])
}

/// [`isolate_boundaries`] except for the pixels marked `keep` (they keep their label).
pub fn isolate_sharp_boundaries(w: u32, labels: &[u32], keep: &[bool]) -> Vec<u32> {
    let n = labels.len();
    let w = w as usize;
    let h = if w == 0 { 0 } else { n / w };
    (0..n)
        .map(|i| {
            let (x, y, l) = (i % w, i / w, labels[i]);
            let (xs, ys) = (x.saturating_sub(1)..(x + 2).min(w), y.saturating_sub(1)..(y + 2).min(h));
            let differs = ys.into_iter().any(|yy| xs.clone().any(|xx| labels[yy * w + xx] != l));
            if differs && !keep[i] {
                (n + i) as u32
            } else {
                l
            }
        })
        .collect()
}

/// Connected components of the `w × h` grid under the 4-neighbour relation `same(i, j)`.
pub fn label(w: u32, h: u32, same: impl Fn(usize, usize) -> bool) -> Vec<u32> {
    let n = (w * h) as usize;
    let mut parent: Vec<u32> = (0..n as u32).collect();
    for y in 0..h {
        for x in 0..w {
            let i = (y * w + x) as usize;
            let mut join = |j: usize| {
                if same(i, j) {
                    let (a, b) = (find(&mut parent, i as u32), find(&mut parent, j as u32));
                    // Keep the smaller index as the root.
                    if a < b {
                        parent[b as usize] = a;
                    } else if b < a {
                        parent[a as usize] = b;
                    }
                }
            };
            if x + 1 < w {
                join(i + 1);
            }
            if y + 1 < h {
                join(i + w as usize);
            }
        }
    }
    (0..n as u32).map(|i| find(&mut parent, i)).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn labels_are_connected_components() {
        // 5×3: a vertical wall at x = 2 separates left and right; the right part is split in two rows.
        let kind = |i: usize| {
            let (x, y) = (i % 5, i / 5);
            if x == 2 {
                0
            } else if x < 2 {
                1
            } else if y == 0 {
                2
            } else {
                3
            }
        };
        let l = label(5, 3, |i, j| kind(i) == kind(j));
        assert_eq!(l, vec![0, 0, 2, 3, 3, 0, 0, 2, 8, 8, 0, 0, 2, 8, 8]);
    }

    #[test]
    fn a_pixel_touching_another_region_only_at_a_corner_is_isolated() {
        // 4×3: region 1 is the bottom-right pixel alone; pixel (2, 1) meets it only diagonally.
        let labels: Vec<u32> = (0..12).map(|i| (i == 11) as u32).collect();
        let l = isolate_boundaries(4, &labels);
        for i in [6, 7, 10, 11] {
            assert_eq!(l[i], 12 + i as u32, "pixel {i} touches the other region");
        }
        for i in [0, 1, 2, 3, 4, 5, 8, 9] {
            assert_eq!(l[i], 0, "pixel {i} does not");
        }
    }

    /// A plane at z = 5 and, in front of it, a bar 0.3 wide sweeping along x over `sweep` during the shutter.
    fn sweeping_bar(sweep: f32) -> crate::scene::Scene {
        let xml = format!(
            r#"<scene version="3.0.0">
            <sensor type="perspective"><float name="fov" value="40"/>
                <float name="shutter_open" value="0"/><float name="shutter_close" value="1"/>
                <film type="hdrfilm"><integer name="width" value="32"/><integer name="height" value="16"/></film></sensor>
            <shape type="rectangle"><transform name="to_world"><scale value="10"/><translate z="5"/></transform></shape>
            <shape type="rectangle"><animation name="to_world">
                <transform time="0"><scale x="0.15" y="2"/><translate x="{a}" z="3"/></transform>
                <transform time="1"><scale x="0.15" y="2"/><translate x="{b}" z="3"/></transform>
            </animation></shape>
        </scene>"#,
            a = -sweep / 2.0,
            b = sweep / 2.0
        );
        crate::scene::builder::load_str(&xml, std::path::Path::new("."), &[]).unwrap()
    }

    #[test]
    fn pixels_a_moving_occluder_sweeps_over_are_one_region_not_isolated() {
        // The bar (0.3 wide, 32 px ≈ 2.18 units at z = 3) sweeps 1.2 units: about 22 columns see it for
        // part of the shutter. Labelled by the mid-shutter central ray alone, the bar's 4 columns and the
        // columns beside them were isolated and the other swept pixels split between bar and plane;
        // their samples mix bar and plane over the shutter in every one of them.
        let s = sweeping_bar(1.2);
        let l = primary_regions(&s);
        let n = 32 * 16;
        let row = 8usize;
        // Columns 10..22 (x within ±0.41 of the image centre: the sweep's half of 0.6 less a margin) see the bar
        // for part of the shutter; none for all of it (the bar is 4.4 px wide, it moves 17.6 px).
        let swept: Vec<usize> = (10..22).map(|x| row * 32 + x).collect();
        for &i in &swept {
            assert!((l[i] as usize) < n, "swept pixel {i} isolated: {:?}", &l[row * 32..row * 32 + 32]);
            assert_eq!(l[i], l[swept[0]], "swept pixels in one region: {:?}", &l[row * 32..row * 32 + 32]);
        }
        // The plane far from the sweep is another region, and the same bar at rest keeps its sharp edges.
        assert_ne!(l[row * 32], l[swept[0]]);
        let still = primary_regions(&sweeping_bar(0.0));
        let still_row = &still[row * 32..row * 32 + 32];
        assert_ne!(still_row[16], still_row[0], "a still bar is its own region: {still_row:?}");
        // Its edges (px 13.8 and 18.2) cross columns 13 and 18 only.
        assert!(still_row[13] as usize >= n && still_row[18] as usize >= n, "a still bar's edge pixels are isolated: {still_row:?}");
    }

    #[test]
    fn a_still_edge_behind_a_moving_occluder_splits_its_region() {
        // The sweeping bar (z = 3) passes over a still step: a rectangle at z = 4 covering x < 0.0273, 0.3 px
        // into column 16 (0.090994 units per pixel at z = 4; or 0.7 px into column 15 if the image's x runs
        // against the world's: either way between the centres of columns 15 and 16). The swept pixels (columns
        // 10..22) are two regions, split there, and none is isolated (moving pixels are kept).
        let xml = r#"<scene version="3.0.0">
            <sensor type="perspective"><float name="fov" value="40"/>
                <float name="shutter_open" value="0"/><float name="shutter_close" value="1"/>
                <film type="hdrfilm"><integer name="width" value="32"/><integer name="height" value="16"/></film></sensor>
            <shape type="rectangle"><transform name="to_world"><scale value="10"/><translate z="5"/></transform></shape>
            <shape type="rectangle"><transform name="to_world"><scale x="5" y="10"/><translate x="-4.9727" z="4"/></transform></shape>
            <shape type="rectangle"><animation name="to_world">
                <transform time="0"><scale x="0.15" y="2"/><translate x="-0.6" z="3"/></transform>
                <transform time="1"><scale x="0.15" y="2"/><translate x="0.6" z="3"/></transform>
            </animation></shape>
        </scene>"#;
        let s = crate::scene::builder::load_str(xml, std::path::Path::new("."), &[]).unwrap();
        let l = primary_regions(&s);
        let n = 32 * 16;
        for y in 4..12usize {
            let row = &l[y * 32..y * 32 + 32];
            assert!((10..22).all(|x| (row[x] as usize) < n), "row {y}: no swept pixel is isolated: {row:?}");
            assert!((10..16).all(|x| row[x] == row[10]) && (16..22).all(|x| row[x] == row[21]), "row {y}: each side is one region: {row:?}");
            assert_ne!(row[10], row[21], "row {y}: the step separates the two sides: {row:?}");
            assert!(row[10] != row[0] && row[21] != row[31], "row {y}: and both differ from the still pixels beside the sweep: {row:?}");
        }
        // Without the step the swept pixels are one region (`pixels_a_moving_occluder_sweeps_over_are_one_region_not_isolated`).
    }

    #[test]
    fn only_pixels_whose_own_footprint_a_still_edge_crosses_are_isolated() {
        // A still bar whose edges fall 0.3 px into columns 12 and 19 (px 12.3 and 19.7; 0.06824 units per
        // pixel at z = 3). Columns 12 and 19 hold both surfaces and are isolated; columns 11 and 20 (all
        // plane) and 13 and 18 (all bar) have a neighbour whose central ray sees the other surface, which
        // isolated them too (their own samples then got no filtering), though their footprints are pure.
        let xml = r#"<scene version="3.0.0">
            <sensor type="perspective"><float name="fov" value="40"/>
                <film type="hdrfilm"><integer name="width" value="32"/><integer name="height" value="16"/></film></sensor>
            <shape type="rectangle"><transform name="to_world"><scale value="10"/><translate z="5"/></transform></shape>
            <shape type="rectangle"><transform name="to_world"><scale x="0.25249" y="2"/><translate z="3"/></transform></shape>
        </scene>"#;
        let s = crate::scene::builder::load_str(xml, std::path::Path::new("."), &[]).unwrap();
        let l = primary_regions(&s);
        let n = 32 * 16;
        for y in 0..16usize {
            let row = &l[y * 32..y * 32 + 32];
            assert!(row[12] as usize >= n && row[19] as usize >= n, "row {y}: the crossed columns are isolated: {row:?}");
            assert!(row[11] == row[0] && row[20] == row[31] && (row[20] as usize) < n, "row {y}: the plane's pure columns keep its labels: {row:?}");
            assert!((13..19).all(|x| row[x] == row[15] && (row[x] as usize) < n) && row[15] != l[0], "row {y}: the bar's: {row:?}");
        }
    }

    #[test]
    fn a_sphere_in_front_of_a_plane_is_its_own_region() {
        let xml = r#"<scene version="3.0.0">
            <sensor type="perspective"><float name="fov" value="40"/>
                <film type="hdrfilm"><integer name="width" value="24"/><integer name="height" value="16"/></film></sensor>
            <shape type="rectangle"><transform name="to_world"><scale value="10"/><translate z="5"/></transform></shape>
            <shape type="sphere"><point name="center" x="0" y="0" z="3"/><float name="radius" value="0.4"/></shape>
        </scene>"#;
        let s = crate::scene::builder::load_str(xml, std::path::Path::new("."), &[]).unwrap();
        let l = primary_regions(&s);
        let n = 24 * 16;
        let (centre, corner) = (l[8 * 24 + 12], l[0]);
        assert_ne!(centre, corner, "sphere and plane differ");
        let sphere = l.iter().filter(|&&v| v == centre).count();
        let plane = l.iter().filter(|&&v| v == corner).count();
        let boundary: Vec<usize> = (0..n).filter(|&i| l[i] as usize == n + i).collect();
        assert_eq!(sphere + plane + boundary.len(), n, "the plane wraps around the sphere; the rest is the silhouette");
        assert!(sphere > 4 && plane > sphere && boundary.len() > 8);
        // Boundary pixels lie next to both surfaces' pixels or other boundary pixels only.
        for &i in &boundary {
            let (x, y) = ((i % 24) as f32 + 0.5 - 12.0, (i / 24) as f32 + 0.5 - 8.0);
            assert!((x * x + y * y).sqrt() < 8.0, "silhouette pixel {i} far from the sphere");
        }
    }
}
