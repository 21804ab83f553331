//! Microfacet normal distributions as Mitsuba 3 defines them: Beckmann (the default) and
//! GGX/Trowbridge–Reitz, isotropic or anisotropic (`alpha_u` along the shading tangent s,
//! `alpha_v` along t), roughness clamped to at least 1e-4, Smith's separable masking
//! (the exact Smith form for Beckmann, see [`Microfacet::g1`]), and visible-normal sampling (Heitz 2018 for GGX;
//! Beckmann by inverting the slope CDF numerically, as in Jakob 2014). With
//! `sample_visible = false` the normals are drawn from D(m) cos θm.
use super::fresnel::{fresnel_dielectric, reflect_about, refract_about};
use crate::error::{Error, Result};
use crate::math::warp::square_to_uniform_disk_concentric;
use crate::math::{vec3, Vec2, Vec3};
use crate::scene::loader::PluginLoader;
use crate::scene::props::Node;
use crate::textures::FloatParam;
use std::f32::consts::PI;
use std::sync::OnceLock;

#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum MicrofacetType {
    Beckmann,
    Ggx,
}

#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Microfacet {
    pub ty: MicrofacetType,
    pub alpha_u: f32,
    pub alpha_v: f32,
    pub sample_visible: bool,
}

impl Microfacet {
    pub fn new(ty: MicrofacetType, alpha_u: f32, alpha_v: f32, sample_visible: bool) -> Microfacet {
        Microfacet { ty, alpha_u: alpha_u.max(1e-4), alpha_v: alpha_v.max(1e-4), sample_visible }
    }

    pub fn is_isotropic(&self) -> bool {
        self.alpha_u == self.alpha_v
    }

    pub fn scale_alpha(&mut self, s: f32) {
        self.alpha_u *= s;
        self.alpha_v *= s;
    }

    /// D(m), per unit solid angle of m (zero below the horizon).
    #[inline]
    pub fn eval(&self, m: Vec3) -> f32 {
        let ct2 = m.z * m.z;
        let (x, y) = (m.x / self.alpha_u, m.y / self.alpha_v);
        let d = match self.ty {
            MicrofacetType::Beckmann => {
                // Below e^-87 the value is dropped below anyway (d m.z < 1e-20 for any alpha in [1e-4, 1e3]):
                // skipping exp avoids its underflow path and subnormal arithmetic.
                let e = -(x * x + y * y) / ct2;
                if e < -87.0 {
                    0.0
                } else {
                    e.exp() / (PI * self.alpha_u * self.alpha_v * ct2 * ct2)
                }
            }
            MicrofacetType::Ggx => {
                let t = x * x + y * y + ct2;
                1.0 / (PI * self.alpha_u * self.alpha_v * t * t)
            }
        };
        // Mitsuba drops negligible values to avoid numerical trouble downstream.
        if d * m.z > 1e-20 {
            d
        } else {
            0.0
        }
    }

    /// Smith's masking G1(v, m); zero when v sees the back of m.
    #[inline]
    pub fn g1(&self, v: Vec3, m: Vec3) -> f32 {
        if v.dot(m) * v.z <= 0.0 {
            return 0.0;
        }
        let xy2 = (self.alpha_u * v.x).powi(2) + (self.alpha_v * v.y).powi(2);
        if xy2 == 0.0 {
            return 1.0;
        }
        let tan2 = xy2 / (v.z * v.z);
        match self.ty {
            MicrofacetType::Beckmann => {
                // The exact Smith form 1/(1 + Λ), Λ = (erf(a) - 1)/2 + exp(-a²)/(2a√π).
                // Mitsuba uses Walter's rational fit (< 0.35% off); the exact form keeps the
                // visible-normal density normalised, so sampling matches pdf exactly.
                let a = 1.0 / tan2.sqrt();
                if a > 6.0 {
                    1.0
                } else {
                    let (erf_a, gauss) = erf_f32_gauss(a);
                    let lambda = 0.5 * (erf_a - 1.0) + gauss / (2.0 * a * std::f32::consts::PI.sqrt());
                    1.0 / (1.0 + lambda)
                }
            }
            MicrofacetType::Ggx => 2.0 / (1.0 + (1.0 + tan2).sqrt()),
        }
    }

    #[inline]
    pub fn g(&self, wi: Vec3, wo: Vec3, m: Vec3) -> f32 {
        self.g1(wi, m) * self.g1(wo, m)
    }

    /// Density of [`Microfacet::sample`] for the normal m (wi.z > 0).
    #[inline]
    pub fn pdf(&self, wi: Vec3, m: Vec3) -> f32 {
        let d = self.eval(m);
        if self.sample_visible {
            d * self.g1(wi, m) * wi.dot(m).abs() / wi.z
        } else {
            d * m.z
        }
    }

    /// Draw a microfacet normal for the direction wi (wi.z > 0); returns (m, pdf).
    pub fn sample(&self, wi: Vec3, u: Vec2) -> (Vec3, f32) {
        let m = self.sample_normal(wi, u);
        (m, self.pdf(wi, m))
    }

    /// The normal of [`Microfacet::sample`] without its density.
    #[inline]
    pub fn sample_normal(&self, wi: Vec3, u: Vec2) -> Vec3 {
        if self.sample_visible {
            match self.ty {
                MicrofacetType::Ggx => self.sample_visible_ggx(wi, u),
                MicrofacetType::Beckmann => self.sample_visible_beckmann(wi, u),
            }
        } else {
            self.sample_all(u)
        }
    }

    /// Normals with density D(m) cos θm.
    fn sample_all(&self, u: Vec2) -> Vec3 {
        let phi0 = 2.0 * PI * u.y;
        let (mut sin_phi, mut cos_phi) = phi0.sin_cos();
        let alpha2 = if self.is_isotropic() {
            self.alpha_u * self.alpha_u
        } else {
            // tan φ = (αv/αu) tan φ0, same quadrant
            let (x, y) = (self.alpha_u * cos_phi, self.alpha_v * sin_phi);
            let r = (x * x + y * y).sqrt();
            cos_phi = x / r;
            sin_phi = y / r;
            1.0 / ((cos_phi / self.alpha_u).powi(2) + (sin_phi / self.alpha_v).powi(2))
        };
        let tan2 = match self.ty {
            MicrofacetType::Beckmann => -alpha2 * (1.0 - u.x).ln(),
            MicrofacetType::Ggx => alpha2 * u.x / (1.0 - u.x),
        };
        let cos_theta = 1.0 / (1.0 + tan2).sqrt();
        let sin_theta = (1.0 - cos_theta * cos_theta).max(0.0).sqrt();
        vec3(cos_phi * sin_theta, sin_phi * sin_theta, cos_theta)
    }

    /// Heitz 2018, "Sampling the GGX Distribution of Visible Normals": sample the projected
    /// area of a hemisphere in the stretched configuration, then unstretch.
    fn sample_visible_ggx(&self, wi: Vec3, u: Vec2) -> Vec3 {
        let vh = vec3(self.alpha_u * wi.x, self.alpha_v * wi.y, wi.z).normalize();
        let len2 = vh.x * vh.x + vh.y * vh.y;
        let t1 = if len2 > 0.0 { vec3(-vh.y, vh.x, 0.0) / len2.sqrt() } else { vec3(1.0, 0.0, 0.0) };
        let t2 = vh.cross(t1);
        let p = square_to_uniform_disk_concentric(u);
        let s = 0.5 * (1.0 + vh.z);
        let p2 = (1.0 - s) * (1.0 - p.x * p.x).max(0.0).sqrt() + s * p.y;
        let pz = (1.0 - p.x * p.x - p2 * p2).max(0.0).sqrt();
        let nh = t1 * p.x + t2 * p2 + vh * pz;
        vec3(self.alpha_u * nh.x, self.alpha_v * nh.y, nh.z.max(0.0)).normalize()
    }

    /// Visible Beckmann normals: sample the slope distribution of the unit-roughness
    /// configuration seen from the stretched direction, then rotate and unstretch.
    fn sample_visible_beckmann(&self, wi: Vec3, u: Vec2) -> Vec3 {
        let w = vec3(self.alpha_u * wi.x, self.alpha_v * wi.y, wi.z).normalize();
        let r = (w.x * w.x + w.y * w.y).sqrt();
        let (sin_phi, cos_phi) = if r > 0.0 { (w.y / r, w.x / r) } else { (0.0, 1.0) };
        let (sx, sy) = beckmann_slopes_11(w.z.clamp(-1.0, 1.0), u);
        let slope_x = (cos_phi * sx - sin_phi * sy) * self.alpha_u;
        let slope_y = (sin_phi * sx + cos_phi * sy) * self.alpha_v;
        vec3(-slope_x, -slope_y, 1.0).normalize()
    }
}

/// Slopes of visible normals for the unit-roughness Beckmann distribution seen at cos θ: the x
/// slope inverts the CDF C(b) ∝ 1 + b + tanθ/√π exp(-erfinv(b)²) over b = erf(x) ∈ [-1, erf(cot θ)]
/// (Newton safeguarded by bisection), the y slope is an independent Gaussian of variance 1/2.
/// Single precision throughout (CDF error ~1e-6, far below what sampling can resolve).
fn beckmann_slopes_11(cos_theta: f32, u: Vec2) -> (f32, f32) {
    let ux = u.x.clamp(1e-6, 1.0 - 1e-6);
    let uy = u.y.clamp(1e-6, 1.0 - 1e-6);
    let sin_theta = (1.0 - cos_theta * cos_theta).max(0.0).sqrt();
    let tan = sin_theta / cos_theta;
    let inv_sqrt_pi = 1.0 / std::f32::consts::PI.sqrt();
    let (hi0, tail) = if tan > 1e-7 {
        let cot = 1.0 / tan;
        // Past cot = 8 the tail (< 1e-29) vanishes beside 1 + erf(cot) = 2: skip its exp (and underflow).
        (erf_f32(cot), if cot > 8.0 { 0.0 } else { tan * inv_sqrt_pi * (-cot * cot).exp() })
    } else {
        (1.0, 0.0)
    };
    let target = ux * (1.0 + hi0 + tail);
    let (mut lo, mut hi) = (-1.0f32, hi0);
    let mut b = -1.0 + ux * (1.0 + hi0);
    let (b_min, b_max) = (-1.0 + 1e-7, 1.0 - 1e-7);
    let mut slope_x = None;
    for _ in 0..24 {
        let x = erfinv_f32(b);
        let f = 1.0 + b + tan * inv_sqrt_pi * (-x * x).exp() - target;
        if f.abs() < 1e-6 {
            // The converged slope, unless clamping below would change b.
            slope_x = (b >= b_min && b <= b_max).then_some(x);
            break;
        }
        if f > 0.0 {
            hi = b;
        } else {
            lo = b;
        }
        let mut nb = b - f / (1.0 - x * tan);
        if !(nb > lo && nb < hi) {
            nb = 0.5 * (lo + hi);
        }
        b = nb;
    }
    (slope_x.unwrap_or_else(|| erfinv_f32(b.clamp(b_min, b_max))), erfinv_f32(2.0 * uy - 1.0))
}

/// Giles' single-precision inverse error function ("Approximating the erfinv function", 2010).
#[inline]
pub fn erfinv_f32(y: f32) -> f32 {
    let w = -((1.0 - y) * (1.0 + y)).ln();
    if w < 5.0 {
        let w = w - 2.5;
        let mut p = 2.81022636e-08f32;
        for c in [3.43273939e-07, -3.5233877e-06, -4.39150654e-06, 0.00021858087, -0.00125372503, -0.00417768164, 0.246640727, 1.50140941] {
            p = c + p * w;
        }
        p * y
    } else {
        let w = w.sqrt() - 3.0;
        let mut p = -0.000200214257f32;
        for c in [0.000100950558, 0.00134934322, -0.00367342844, 0.00573950773, -0.0076224613, 0.00943887047, 1.00167406, 2.83297682] {
            p = c + p * w;
        }
        p * y
    }
}

/// Single-precision erf (Abramowitz & Stegun 7.1.26, |error| < 1.5e-7).
#[inline]
pub fn erf_f32(x: f32) -> f32 {
    let a = x.abs();
    if a >= 6.0 {
        // 1 - poly e^-36 rounds to 1 exactly: skip the exp (and its underflow further out).
        return if x < 0.0 { -1.0 } else { 1.0 };
    }
    let r = erf_f32_gauss(a).0;
    if x < 0.0 {
        -r
    } else {
        r
    }
}

/// `(erf_f32(a), exp(-a²))` for a ≥ 0, sharing the exponential (A&S 7.1.26: erf = 1 - poly(t) exp(-a²)).
#[inline(always)]
pub(crate) fn erf_f32_gauss(a: f32) -> (f32, f32) {
    let t = 1.0 / (1.0 + 0.3275911 * a);
    let poly = t * (0.254829592 + t * (-0.284496736 + t * (1.421413741 + t * (-1.453152027 + t * 1.061405429))));
    let gauss = (-a * a).exp();
    (1.0 - poly * gauss, gauss)
}

/// The error function, to double precision (Taylor series below 2.5, continued fraction for
/// erfc above).
pub fn erf(x: f64) -> f64 {
    let a = x.abs();
    let r = if a < 2.5 {
        let x2 = a * a;
        let (mut term, mut sum) = (a, a);
        let mut n = 0.0;
        loop {
            n += 1.0;
            term *= -x2 / n;
            let t = term / (2.0 * n + 1.0);
            sum += t;
            if t.abs() < 1e-17 * sum.abs() {
                break;
            }
        }
        sum * 2.0 / std::f64::consts::PI.sqrt()
    } else if a > 6.0 {
        1.0
    } else {
        // erfc(a) = exp(-a²)/√π · 1/(a + (1/2)/(a + 1/(a + (3/2)/(a + ...))))
        let mut k = a;
        for i in (1..80).rev() {
            k = a + (i as f64 * 0.5) / k;
        }
        1.0 - (-a * a).exp() / (std::f64::consts::PI.sqrt() * k)
    };
    if x < 0.0 {
        -r
    } else {
        r
    }
}

/// Inverse error function on (-1, 1): Giles' single-precision approximation refined by Newton
/// steps on [`erf`].
pub fn erfinv(y: f64) -> f64 {
    if y <= -1.0 {
        return f64::NEG_INFINITY;
    }
    if y >= 1.0 {
        return f64::INFINITY;
    }
    let mut x = erfinv_f32(y as f32) as f64;
    let k = 2.0 / std::f64::consts::PI.sqrt();
    for _ in 0..3 {
        let d = k * (-x * x).exp();
        if d == 0.0 {
            break;
        }
        x -= (erf(x) - y) / d;
    }
    x
}

/// `n`-point Gauss–Legendre nodes and weights on [-1, 1] (Newton on the Legendre recurrence).
pub fn gauss_legendre(n: usize) -> (Vec<f64>, Vec<f64>) {
    let (mut nodes, mut weights) = (vec![0.0; n], vec![0.0; n]);
    for i in 0..n {
        let mut x = (std::f64::consts::PI * (i as f64 + 0.75) / (n as f64 + 0.5)).cos();
        let mut dp = 1.0;
        for _ in 0..100 {
            let (mut p0, mut p1) = (1.0, x);
            for k in 2..=n {
                let p2 = ((2 * k - 1) as f64 * x * p1 - (k - 1) as f64 * p0) / k as f64;
                p0 = p1;
                p1 = p2;
            }
            let pn = if n == 0 { 1.0 } else { p1 };
            let pn1 = if n == 1 { 1.0 } else { p0 };
            dp = n as f64 * (x * pn - pn1) / (x * x - 1.0);
            let dx = pn / dp;
            x -= dx;
            if dx.abs() < 1e-15 {
                break;
            }
        }
        nodes[n - 1 - i] = x;
        weights[n - 1 - i] = 2.0 / ((1.0 - x * x) * dp * dp);
    }
    (nodes, weights)
}

/// Directional albedo of rough dielectric reflection (Fresnel × masking) for wi, integrated
/// over the visible-normal sample square by Gauss–Legendre quadrature as Mitsuba's
/// `eval_reflectance` (32² nodes when eta > 1, else 128²). Needs visible sampling.
pub fn eval_reflectance(distr: &Microfacet, wi: Vec3, eta: f32) -> f32 {
    integrate_visible(distr, wi, eta, |m, f, _, _| {
        let wo = reflect_about(wi, m);
        if wo.z <= 0.0 || wi.z <= 0.0 {
            0.0
        } else {
            distr.g1(wo, m) * f
        }
    })
}

/// Directional transmittance through a rough dielectric interface (Mitsuba's
/// `eval_transmittance`).
pub fn eval_transmittance(distr: &Microfacet, wi: Vec3, eta: f32) -> f32 {
    integrate_visible(distr, wi, eta, |m, f, cos_t, eta_ti| {
        let wo = refract_about(wi, m, cos_t, eta_ti);
        if wo.z * wi.z >= 0.0 {
            0.0
        } else {
            distr.g1(wo, m) * (1.0 - f)
        }
    })
}

/// [`gauss_legendre`] of the two orders `integrate_visible` uses, computed once.
fn gauss_legendre_cached(n: usize) -> &'static (Vec<f64>, Vec<f64>) {
    static G32: OnceLock<(Vec<f64>, Vec<f64>)> = OnceLock::new();
    static G128: OnceLock<(Vec<f64>, Vec<f64>)> = OnceLock::new();
    let cell = if n == 32 { &G32 } else { &G128 };
    debug_assert!(n == 32 || n == 128);
    cell.get_or_init(|| gauss_legendre(n))
}

fn integrate_visible(distr: &Microfacet, wi: Vec3, eta: f32, f: impl Fn(Vec3, f32, f32, f32) -> f32) -> f32 {
    let res = if eta > 1.0 { 32 } else { 128 };
    let (nodes, weights) = gauss_legendre_cached(res);
    let mut sum = 0.0f64;
    for (ny, wy) in nodes.iter().zip(weights) {
        for (nx, wx) in nodes.iter().zip(weights) {
            let u = Vec2 { x: (0.5 * nx + 0.5) as f32, y: (0.5 * ny + 0.5) as f32 };
            let m = distr.sample_normal(wi, u);
            let (fr, cos_t, _, eta_ti) = fresnel_dielectric(wi.dot(m), eta);
            sum += f(m, fr, cos_t, eta_ti) as f64 * wx * wy * 0.25;
        }
    }
    sum as f32
}

/// Whether the node gives `name` as a property or a nested texture.
pub fn has_param(node: &Node, name: &str) -> bool {
    node.has(name) || node.children.iter().any(|c| c.name.as_deref() == Some(name))
}

/// `distribution`: "beckmann" (default) or "ggx", case-insensitive.
pub fn load_distribution(node: &Node) -> Result<MicrofacetType> {
    let d = node.string("distribution", "beckmann")?;
    match d.to_lowercase().as_str() {
        "beckmann" => Ok(MicrofacetType::Beckmann),
        "ggx" => Ok(MicrofacetType::Ggx),
        _ => {
            let loc = node.get("distribution").map(|p| p.loc.clone()).unwrap_or_else(|| node.loc.clone());
            Err(Error::at(&loc, format!("{}: invalid distribution '{}', expected 'beckmann' or 'ggx'", node.describe(), d)))
        }
    }
}

/// `alpha` (default 0.1) or both `alpha_u` and `alpha_v`; floats or textures.
pub fn load_alphas<L: PluginLoader + ?Sized>(node: &Node, loader: &mut L) -> Result<(FloatParam, FloatParam)> {
    let (hu, hv, ha) = (has_param(node, "alpha_u"), has_param(node, "alpha_v"), has_param(node, "alpha"));
    if hu || hv {
        if !(hu && hv) {
            return Err(Error::at(&node.loc, format!("{}: both 'alpha_u' and 'alpha_v' must be specified", node.describe())));
        }
        if ha {
            return Err(Error::at(&node.loc, format!("{}: specify either 'alpha' or 'alpha_u'/'alpha_v'", node.describe())));
        }
        let au = loader.float_param(node, "alpha_u", None)?;
        let av = loader.float_param(node, "alpha_v", None)?;
        match (au, av) {
            (Some(au), Some(av)) => Ok((au, av)),
            _ => Err(Error::at(&node.loc, format!("{}: 'alpha_u'/'alpha_v' must be floats or textures", node.describe()))),
        }
    } else {
        let a = loader.float_or(node, "alpha", 0.1)?;
        Ok((a.clone(), a))
    }
}
