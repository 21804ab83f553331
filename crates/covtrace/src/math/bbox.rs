//! Axis-aligned bounding boxes.
use super::ray::Ray;
use super::vector::{vec3, Vec3};

#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Bbox3 {
    pub min: Vec3,
    pub max: Vec3,
}

impl Default for Bbox3 {
    fn default() -> Self {
        Bbox3::EMPTY
    }
}

impl Bbox3 {
    pub const EMPTY: Bbox3 = Bbox3 { min: Vec3::splat(f32::INFINITY), max: Vec3::splat(f32::NEG_INFINITY) };
    #[inline]
    pub fn from_point(p: Vec3) -> Bbox3 {
        Bbox3 { min: p, max: p }
    }
    #[inline]
    pub fn from_points(a: Vec3, b: Vec3) -> Bbox3 {
        Bbox3 { min: a.min(b), max: a.max(b) }
    }
    #[inline]
    pub fn expand(&mut self, p: Vec3) {
        self.min = self.min.min(p);
        self.max = self.max.max(p);
    }
    #[inline]
    pub fn union(&self, o: &Bbox3) -> Bbox3 {
        Bbox3 { min: self.min.min(o.min), max: self.max.max(o.max) }
    }
    #[inline]
    pub fn is_valid(&self) -> bool {
        self.min.x <= self.max.x && self.min.y <= self.max.y && self.min.z <= self.max.z
    }
    #[inline]
    pub fn extent(&self) -> Vec3 {
        self.max - self.min
    }
    #[inline]
    pub fn center(&self) -> Vec3 {
        (self.min + self.max) * 0.5
    }
    #[inline]
    pub fn surface_area(&self) -> f32 {
        if !self.is_valid() {
            return 0.0;
        }
        let e = self.extent();
        2.0 * (e.x * e.y + e.y * e.z + e.z * e.x)
    }
    #[inline]
    pub fn contains(&self, p: Vec3) -> bool {
        p.x >= self.min.x && p.x <= self.max.x && p.y >= self.min.y && p.y <= self.max.y && p.z >= self.min.z && p.z <= self.max.z
    }
    pub fn corners(&self) -> [Vec3; 8] {
        let (a, b) = (self.min, self.max);
        [
            vec3(a.x, a.y, a.z),
            vec3(b.x, a.y, a.z),
            vec3(a.x, b.y, a.z),
            vec3(b.x, b.y, a.z),
            vec3(a.x, a.y, b.z),
            vec3(b.x, a.y, b.z),
            vec3(a.x, b.y, b.z),
            vec3(b.x, b.y, b.z),
        ]
    }
    /// Slab test; returns the entry/exit parameters if the ray overlaps [0, t_max].
    #[inline]
    pub fn intersect(&self, ray: &Ray, inv_d: Vec3) -> Option<(f32, f32)> {
        let t0 = (self.min - ray.o).mul_elem(inv_d);
        let t1 = (self.max - ray.o).mul_elem(inv_d);
        let tmin = t0.min(t1).max_component().max(0.0);
        let tmax = t0.max(t1).min_component().min(ray.t_max) * (1.0 + 2.0 * 1.2e-7 * 3.0);
        if tmin <= tmax { Some((tmin, tmax)) } else { None }
    }
}
