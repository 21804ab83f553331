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
use crate::integrators::RayStats;
use crate::math::vec2;
use crate::scene::Scene;
use rayon::prelude::*;

/// Chord slope limit: `|n · d| ≤ SIN_MAX_SLOPE |d|` (sin 30°).
const SIN_MAX_SLOPE: f32 = 0.5;

#[derive(Clone, Copy)]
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
    let film = &scene.film;
    let [w, h] = film.crop_size;
    let time = scene.sensor.sample_time(0.5);
    let hits: Vec<Option<Primary>> = (0..h)
        .into_par_iter()
        .flat_map_iter(|y| {
            (0..w).map(move |x| {
                let pos = vec2((film.crop_offset[0] + x) as f32 + 0.5, (film.crop_offset[1] + y) as f32 + 0.5);
                let sr = scene.sensor.sample_ray(pos, vec2(0.5, 0.5), time);
                scene
                    .intersect(&sr.ray, sr.t_min, &mut RayStats::default())
                    .map(|si| Primary { shape: si.shape, instance: si.instance, p: si.p, ng: si.ng })
            })
        })
        .collect();
    isolate_boundaries(w, &label(w, h, |i, j| continuous(&hits[i], &hits[j])))
}

/// Pixels with an 8-neighbour in another region may be crossed by the boundary (an occlusion edge inside
/// the pixel: unbounded frequency), so each becomes a region of its own (label `w·h + index`): its value
/// is the mean of its own samples, and its mixed samples stay out of its neighbours' gathers. Diagonal
/// neighbours count: a silhouette's corner can enter a pixel whose four edge neighbours all lie on its
/// side, and that pixel's mixed samples would otherwise feed its neighbours' gathers (and variance).
pub fn isolate_boundaries(w: u32, labels: &[u32]) -> Vec<u32> {
    let n = labels.len();
    let w = w as usize;
    let h = if w == 0 { 0 } else { n / w };
    (0..n)
        .map(|i| {
            let (x, y, l) = (i % w, i / w, labels[i]);
            let (xs, ys) = (x.saturating_sub(1)..(x + 2).min(w), y.saturating_sub(1)..(y + 2).min(h));
            let differs = ys.into_iter().any(|yy| xs.clone().any(|xx| labels[yy * w + xx] != l));
            if differs {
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
