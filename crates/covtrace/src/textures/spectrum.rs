//! Local spectra of textures for the frequency analysis (thesis 3.48–3.49): the covariance of the
//! normalised amplitude spectrum (DC term included, as `texture_cosine_covariance`) of a texture around a
//! point, precomputed per tile of an image by a windowed FFT, and its mapping from uv to the shading frame.
use crate::frequency::linalg::{self, Mat2};
use crate::geometry::SurfaceInteraction;
use crate::probe::measure::Grid;
use rustfft::num_complex::Complex;
use rustfft::{Fft, FftPlanner};
use std::sync::Arc;
use std::f64::consts::PI;

/// Tile size (texels) of the precomputed image spectra. Each tile's spectrum is measured through the
/// Gaussian window of standard deviation `TILE / 2` texels centred on the tile (patch of `6·TILE`: the
/// window is 1.5e-8 at its border; amplitude moments are sensitive to truncation leakage, and a
/// smooth signal that grows across the patch moves the windowed product's peak towards the border: with
/// a patch of `4·TILE` a Gaussian blob of σ = 22 texels measured 1σ off its centre came out 30% too
/// large), so it
/// describes the texture at the scale of about one tile; frequencies below ~`1/(π·TILE)` cycles per texel
/// merge with the DC term.
pub const TILE: usize = 16;

/// Tile sizes (texels) of the levels of a [`SpectrumPyramid`]: windows of σ = 1, 2, 4 and 8 texels; the last
/// is [`TILE`].
pub const LEVEL_TILES: [usize; 4] = [2, 4, 8, TILE];

/// Standard deviation of a texture's spectrum window in pixel footprints, when the footprint is known
/// (`SurfaceInteraction::footprint`): the texture is analysed at the scale of the image's local spectrum,
/// the Gaussian window of σ = 2 pixels of `probe::measure` on images (tests/thesis_scenes.rs
/// `local_image_spectrum`, bench/regions/spectrum.py) and a few pixels, the scale of the adaptive
/// integrator's filters. A texture has no scale-free local spectrum: sharp edges make its second moment
/// depend on how much of the texture the window holds (a 16-texel tile sees an edge almost anywhere on the
/// helicopter's wall, a window of two pixels mostly flat colour).
pub const FOOTPRINT_WINDOW: f64 = 2.0;

/// Largest number of texels whose values [`TileSpectra::compute_with_noise`] caches at once (16 bytes each).
const CACHE_TEXELS: usize = 1 << 20;

/// Amplitude-spectrum covariance (cycles² per unit²) of a Gaussian window of standard deviation `sigma`
/// (primal variance σ² → `1/(4π²σ²)`, as `Covariance::of_primal_gaussian`).
pub fn gaussian_window_variance(sigma: f64) -> f64 {
    1.0 / (4.0 * PI * PI * sigma * sigma)
}

/// Texture spectrum and local contrast at one point.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LocalSpectrum {
    /// Covariance of the texture's own normalised amplitude spectrum (window removed), cycles² per unit².
    pub cov: Mat2,
    /// Relative amplitude `√2·rms/|mean|` of the variation in the window (1 for a full-contrast cosine);
    /// the `ε` of varying roughness (3.50–3.51).
    pub contrast: f64,
}

/// Measures the local spectrum of the signal `f(x, y)` (unit grid spacing) around `(cx, cy)` through the
/// Gaussian window of standard deviation `sigma` on an `n × n` patch (n ≥ 12σ: see [`TILE`]): amplitude covariance of
/// the windowed signal, each bin weighted by `transfer(Ω_x)·transfer(Ω_y)` (the reconstruction filter's
/// response: a texture is seen through its interpolation), minus the window's own spectrum covariance
/// seen through the same response (property 6; `gaussian_window_variance(sigma)` for a flat response),
/// projected on the PSD cone. Exact for spectral lines
/// farther than a few window bandwidths from each other. The integer grid limits the spectrum to the
/// signal's own Nyquist band (½ cycle per unit); the reconstruction's replicas above it are excluded.
///
/// `noise_var(x, y)`: variance of white noise in the texel value (quantisation: [`Bitmap`](super::bitmap::Bitmap)
/// gives `Δ²/12` through its decoding); its expected floor `Σ w²·var` is subtracted from each bin's power
/// before the response and the moments (clamped at zero), and `Σ w·var / Σ w` from the contrast's variance.
/// Zero noise leaves the measurement untouched.
pub fn windowed_spectrum(
    f: impl Fn(i64, i64) -> f64,
    noise_var: impl Fn(i64, i64) -> f64,
    cx: i64,
    cy: i64,
    n: usize,
    sigma: f64,
    transfer: impl Fn(f64) -> f64,
) -> LocalSpectrum {
    windowed_spectrum_in(&Window::new(n, sigma, transfer), f, noise_var, cx, cy)
}

/// What [`windowed_spectrum`] computes once per patch size, window and response (shared by every tile).
struct Window {
    grid: Grid<2>,
    /// Gaussian weight of each patch point, in grid order.
    weights: Vec<f64>,
    /// Integer offset of each grid point from the patch centre, per axis (the patch is square).
    offsets: Vec<i64>,
    /// Frequency of each FFT bin, per axis.
    freqs: Vec<f64>,
    /// Response per FFT bin of one axis.
    resp: Vec<f64>,
    /// The window's own spectrum covariance through the response ([`window_variance_through`]).
    window_var: f64,
    /// The bins of one axis whose response is not zero, in increasing order: only they reach the moments
    /// (a bin of zero response adds exactly nothing), so only their columns are transformed.
    band: Vec<usize>,
    /// The forward FFT of one patch axis, planned once.
    fft: Arc<dyn Fft<f64>>,
}

/// Buffers of one patch measurement, reused from patch to patch (one per worker).
struct PatchScratch {
    data: Vec<Complex<f64>>,
    line: Vec<Complex<f64>>,
    fft: Vec<Complex<f64>>,
    /// Amplitudes of the band's bins (`band × band`, the first axis slowest).
    amp: Vec<f64>,
}

impl PatchScratch {
    fn new(win: &Window) -> PatchScratch {
        let n = win.grid.n[0];
        let zero = Complex::new(0.0, 0.0);
        PatchScratch {
            data: Vec::with_capacity(n * n),
            line: vec![zero; n],
            fft: vec![zero; win.fft.get_inplace_scratch_len()],
            amp: Vec::with_capacity(win.band.len() * win.band.len()),
        }
    }
}

impl Window {
    fn new(n: usize, sigma: f64, transfer: impl Fn(f64) -> f64) -> Window {
        let grid = Grid::new([n, n], [n as f64 / 2.0; 2]);
        let weights = (0..grid.len())
            .map(|k| {
                let p = grid.point(k);
                (-(p[0] * p[0] + p[1] * p[1]) / (2.0 * sigma * sigma)).exp()
            })
            .collect();
        let resp: Vec<f64> = (0..n).map(|k| transfer(grid.freq(0, k))).collect();
        let window_var = window_variance_through(&grid, sigma, &resp);
        let offsets: Vec<i64> = (0..n).map(|k| grid.point(k * n)[0] as i64).collect();
        assert!(offsets.windows(2).all(|o| o[1] == o[0] + 1), "patch offsets must be consecutive");
        let freqs = (0..n).map(|k| grid.freq(0, k)).collect();
        let fft = FftPlanner::<f64>::new().plan_fft_forward(n);
        let band = (0..n).filter(|&k| resp[k] != 0.0).collect();
        Window { grid, weights, offsets, freqs, resp, window_var, band, fft }
    }

    /// `|FFT|` of the `n × n` patch `data` (grid order), as `probe::measure::amplitude` (rows, then
    /// columns, with the same plan: the same values) without planning and allocating per line. The oracle of
    /// [`Window::band_amplitude`].
    #[cfg(test)]
    fn amplitude(&self, data: &[f64]) -> Vec<f64> {
        let n = self.grid.n[0];
        let mut rows: Vec<Complex<f64>> = data.iter().map(|&v| Complex::new(v, 0.0)).collect();
        let mut scratch = vec![Complex::new(0.0, 0.0); self.fft.get_inplace_scratch_len()];
        self.fft.process_with_scratch(&mut rows, &mut scratch);
        let mut cols = vec![Complex::new(0.0, 0.0); n * n];
        for i in 0..n {
            for j in 0..n {
                cols[j * n + i] = rows[i * n + j];
            }
        }
        self.fft.process_with_scratch(&mut cols, &mut scratch);
        let mut amp = vec![0.0; n * n];
        for j in 0..n {
            for i in 0..n {
                amp[i * n + j] = modulus(cols[j * n + i]);
            }
        }
        amp
    }

    /// [`Window::amplitude`] at the band's bins only, into `s.amp` (`band × band`, first axis slowest), from the
    /// row-transformed patch in `s.data`: each band column is transformed alone with the same plan (the same
    /// values as the transform of all columns, bit for bit: test `band_amplitude_equals_the_full_transform`).
    fn band_amplitude(&self, s: &mut PatchScratch) {
        let n = self.grid.n[0];
        self.fft.process_with_scratch(&mut s.data, &mut s.fft);
        s.amp.clear();
        s.amp.resize(self.band.len() * self.band.len(), 0.0);
        let k = self.band.len();
        for (jj, &j) in self.band.iter().enumerate() {
            for i in 0..n {
                s.line[i] = s.data[i * n + j];
            }
            self.fft.process_with_scratch(&mut s.line, &mut s.fft);
            for (ii, &i) in self.band.iter().enumerate() {
                s.amp[ii * k + jj] = modulus(s.line[i]);
            }
        }
    }
}

/// `|c|` as `√(re² + im²)`: libm's `hypot` (`Complex::norm`) guards against overflow that a patch of texel values
/// cannot reach, at ~50 instructions a bin; both are within an ulp or so of the exact modulus.
#[inline]
fn modulus(c: Complex<f64>) -> f64 {
    (c.re * c.re + c.im * c.im).sqrt()
}

fn windowed_spectrum_in(win: &Window, f: impl Fn(i64, i64) -> f64, noise_var: impl Fn(i64, i64) -> f64, cx: i64, cy: i64) -> LocalSpectrum {
    windowed_spectrum_with(win, &mut PatchScratch::new(win), columns_of(win, |x, y| (f(x, y), noise_var(x, y))), cx, cy)
}

/// A patch column provider for [`windowed_spectrum_with`] from a pointwise `texel(x, y)` (one `Vec` per column).
fn columns_of(win: &Window, texel: impl Fn(i64, i64) -> (f64, f64)) -> impl Fn(i64, i64) -> Vec<(f64, f64)> {
    let n = win.grid.n[0] as i64;
    move |x, y0| (y0..y0 + n).map(|y| texel(x, y)).collect()
}

/// [`windowed_spectrum`] with the window's precomputed tables and reused buffers. Only the bins of non-zero
/// response are transformed and summed (in the order of all bins: the same sums, bit for bit).
/// `column(x, y0)`: the value and the noise variance at `(x, y0)`, `(x, y0 + 1)`, … (at least the patch's side).
fn windowed_spectrum_with<C: AsRef<[(f64, f64)]>>(win: &Window, s: &mut PatchScratch, column: impl Fn(i64, i64) -> C, cx: i64, cy: i64) -> LocalSpectrum {
    let grid = win.grid;
    let (mut sw, mut s1, mut s2) = (0.0, 0.0, 0.0);
    let (mut floor, mut noise_mean) = (0.0, 0.0);
    let n = grid.n[0];
    s.data.clear();
    // Grid order (the last axis fastest), as `grid.point(k)`: one column of the patch after the other (the
    // offsets are consecutive integers).
    for (i, &ox) in win.offsets.iter().enumerate() {
        let col = column(cx + ox, cy + win.offsets[0]);
        let col = &col.as_ref()[..n];
        s.data.extend(win.weights[i * n..(i + 1) * n].iter().zip(col).map(|(&w, &(v, nv))| {
            sw += w;
            s1 += w * v;
            s2 += w * v * v;
            floor += w * w * nv;
            noise_mean += w * nv;
            Complex::new(w * v, 0.0)
        }));
    }
    win.band_amplitude(s);
    if floor > 0.0 {
        // White noise adds E|N|² = Σ w²·var to every bin's power (the unnormalised DFT of w·noise). The
        // moments weigh amplitudes, and a bin of pure noise keeps E√max(|N|² − floor, 0) = (√π/2)e⁻¹·√floor
        // after the subtraction (|N|² exponential): over the thousands of noise bins that still dominates
        // (+33% → +12% on a 16-bit blob 2σ off its centre). So a bin counts as signal only above the power
        // pure noise exceeds in about one bin of the patch (P(|N|² > k·floor) = e⁻ᵏ, k = ln(bins)).
        let threshold = floor * ((n * n) as f64).ln();
        for a in s.amp.iter_mut() {
            let p = *a * *a;
            *a = if p > threshold { (p - floor).sqrt() } else { 0.0 };
        }
    }
    let resp = &win.resp;
    let k = win.band.len();
    let (mut total, mut m) = (0.0, [[0.0; 2]; 2]);
    for (ii, &i) in win.band.iter().enumerate() {
        for (jj, &j) in win.band.iter().enumerate() {
            let a = s.amp[ii * k + jj] * resp[i] * resp[j];
            let f = [win.freqs[i], win.freqs[j]];
            total += a;
            for p in 0..2 {
                for q in 0..2 {
                    m[p][q] += a * f[p] * f[q];
                }
            }
        }
    }
    let mean = s1 / sw;
    let var = (s2 / sw - mean * mean - noise_mean / sw).max(0.0);
    let contrast = if mean.abs() > 0.0 { (2.0 * var).sqrt() / mean.abs() } else { 0.0 };
    if !(total > 0.0) {
        return LocalSpectrum { cov: [[0.0; 2]; 2], contrast };
    }
    let w = win.window_var;
    let c = [[m[0][0] / total - w, m[0][1] / total], [m[1][0] / total, m[1][1] / total - w]];
    LocalSpectrum { cov: linalg::psd_clamp(&c), contrast }
}

/// The covariance per axis of the window's own spectrum `exp(−2π²σ²Ω²)` on the grid's bins seen through
/// the same per-bin response as the signal: what the DC line of the signal becomes in the measurement, so
/// subtracting it removes the window exactly for the DC part even where the response is not flat across
/// the window's bandwidth (the analytic `gaussian_window_variance` ignores the response: +4% on a blob of
/// σ = 22 texels through the bilinear `sinc²`).
fn window_variance_through(grid: &Grid<2>, sigma: f64, resp: &[f64]) -> f64 {
    let (mut total, mut second) = (0.0, 0.0);
    for (k, r) in resp.iter().enumerate() {
        let f = grid.freq(0, k);
        let w = (-2.0 * PI * PI * sigma * sigma * f * f).exp() * r;
        total += w;
        second += w * f * f;
    }
    if total > 0.0 {
        second / total
    } else {
        gaussian_window_variance(sigma)
    }
}

/// Response of linear (tent) interpolation at `f` cycles per sample: `sinc²(f)`.
pub fn tent_response(f: f64) -> f64 {
    box_response(f).powi(2)
}

/// Response of nearest-sample (box) reconstruction at `f` cycles per sample: `sinc(f) = sin(πf)/(πf)`.
pub fn box_response(f: f64) -> f64 {
    if f == 0.0 {
        1.0
    } else {
        ((PI * f).sin() / (PI * f)).abs()
    }
}

/// `(0..n).map(|k| f(&mut state, k))` in index order on `rayon::current_num_threads()` plain threads (the
/// caller one of them), each with its own `init()` state, claiming `chunk` indices at a time. Not rayon tasks:
/// the tracer builds a table inside a `OnceLock` at its first lookup, and the pool's other workers then block
/// on that lock instead of stealing the build's tasks, so a rayon build ran on one core.
pub(crate) fn parallel_map<S, T: Send>(n: usize, chunk: usize, init: impl Fn() -> S + Sync, f: impl Fn(&mut S, usize) -> T + Sync) -> Vec<T> {
    use std::sync::atomic::{AtomicUsize, Ordering};
    let chunk = chunk.max(1);
    let threads = rayon::current_num_threads().min(n.div_ceil(chunk)).max(1);
    let next = AtomicUsize::new(0);
    let work = || {
        let mut state = init();
        let mut done = Vec::new();
        loop {
            let a = next.fetch_add(chunk, Ordering::Relaxed);
            if a >= n {
                return done;
            }
            done.push((a, (a..(a + chunk).min(n)).map(|k| f(&mut state, k)).collect::<Vec<T>>()));
        }
    };
    let mut parts = std::thread::scope(|scope| {
        let helpers: Vec<_> = (1..threads).map(|_| scope.spawn(work)).collect();
        let mut parts = work();
        for h in helpers {
            parts.extend(h.join().unwrap_or_else(|e| std::panic::resume_unwind(e)));
        }
        parts
    });
    parts.sort_unstable_by_key(|p| p.0);
    parts.into_iter().flat_map(|p| p.1).collect()
}

/// Per-tile local spectra of a `width × height` scalar image (cycles² per texel²), interpolated
/// bilinearly between tile centres (a convex combination of PSD matrices stays PSD).
#[derive(Debug)]
pub struct TileSpectra {
    pub tiles_x: usize,
    pub tiles_y: usize,
    pub tile: usize,
    pub wrap_x: bool,
    pub wrap_y: bool,
    pub tiles: Vec<LocalSpectrum>,
}

impl TileSpectra {
    /// `texel(x, y)` must accept any integer coordinates (apply the image's wrap mode); `wrap_x/y`: whether
    /// the interpolation between tiles wraps around (repeat) or clamps at the border.
    /// `transfer`: the reconstruction filter's response per axis ([`tent_response`], [`box_response`]).
    pub fn compute(
        width: usize,
        height: usize,
        wrap_x: bool,
        wrap_y: bool,
        texel: impl Fn(i64, i64) -> f64 + Sync,
        transfer: impl Fn(f64) -> f64 + Sync,
    ) -> TileSpectra {
        Self::compute_with_noise(width, height, wrap_x, wrap_y, texel, |_, _| 0.0, transfer)
    }

    /// [`compute`](Self::compute) for texels carrying white noise of variance `noise_var(x, y)` (quantisation),
    /// whose floor is removed from each tile's spectrum (see [`windowed_spectrum`]).
    pub fn compute_with_noise(
        width: usize,
        height: usize,
        wrap_x: bool,
        wrap_y: bool,
        texel: impl Fn(i64, i64) -> f64 + Sync,
        noise_var: impl Fn(i64, i64) -> f64 + Sync,
        transfer: impl Fn(f64) -> f64 + Sync,
    ) -> TileSpectra {
        Self::compute_cached(width, height, wrap_x, wrap_y, texel, noise_var, transfer, CACHE_TEXELS)
    }

    #[allow(clippy::too_many_arguments)]
    fn compute_cached(
        width: usize,
        height: usize,
        wrap_x: bool,
        wrap_y: bool,
        texel: impl Fn(i64, i64) -> f64 + Sync,
        noise_var: impl Fn(i64, i64) -> f64 + Sync,
        transfer: impl Fn(f64) -> f64 + Sync,
        cache_texels: usize,
    ) -> TileSpectra {
        Self::compute_tiled(width, height, wrap_x, wrap_y, texel, noise_var, transfer, cache_texels, TILE)
    }

    /// [`compute_with_noise`](Self::compute_with_noise) with tiles of `tile` texels (window σ = `tile / 2`).
    #[allow(clippy::too_many_arguments)]
    fn compute_tiled(
        width: usize,
        height: usize,
        wrap_x: bool,
        wrap_y: bool,
        texel: impl Fn(i64, i64) -> f64 + Sync,
        noise_var: impl Fn(i64, i64) -> f64 + Sync,
        transfer: impl Fn(f64) -> f64 + Sync,
        cache_texels: usize,
        tile: usize,
    ) -> TileSpectra {
        let tile = tile.min(width.max(height)).max(1);
        let (tiles_x, tiles_y) = (width.div_ceil(tile), height.div_ceil(tile));
        let sigma = tile as f64 / 2.0;
        let n = 6 * tile;
        let win = Window::new(n, sigma, &transfer);
        // The patches overlap (each texel is in 36 of them): `texel` and `noise_var` (an sRGB slope per
        // channel) are evaluated once per coordinate into a cache covering a band of tile rows, then read
        // by the band's patches. The same values at the same coordinates: the tiles are unchanged.
        let half = (n / 2) as i64;
        let x0 = (tile / 2) as i64 - half;
        let cols = (tiles_x - 1) * tile + n;
        let band = (cache_texels / cols).saturating_sub(n - tile).div_euclid(tile).clamp(1, tiles_y);
        let mut tiles = Vec::with_capacity(tiles_x * tiles_y);
        for ty0 in (0..tiles_y).step_by(band) {
            let ty1 = (ty0 + band).min(tiles_y);
            let y0 = (ty0 * tile + tile / 2) as i64 - half;
            let rows = (ty1 - ty0 - 1) * tile + n;
            // Column-major (y fastest): a patch reads its columns as slices.
            let cache: Vec<(f64, f64)> = parallel_map(rows * cols, 4096, || (), |_, k| {
                let (x, y) = (x0 + (k / rows) as i64, y0 + (k % rows) as i64);
                (texel(x, y), noise_var(x, y))
            });
            let at = |x: i64, y: i64| &cache[(x - x0) as usize * rows + (y - y0) as usize..];
            let first = ty0 * tiles_x;
            tiles.extend(parallel_map((ty1 - ty0) * tiles_x, 8, || PatchScratch::new(&win), |s, i| {
                let k = first + i;
                let (tx, ty) = (k % tiles_x, k / tiles_x);
                let (cx, cy) = ((tx * tile + tile / 2) as i64, (ty * tile + tile / 2) as i64);
                windowed_spectrum_with(&win, s, at, cx, cy)
            }));
        }
        TileSpectra { tiles_x, tiles_y, tile, wrap_x, wrap_y, tiles }
    }

    /// Local spectrum at continuous texel coordinates `(x, y)` (texel `i` covers `[i, i+1)`).
    pub fn lookup(&self, x: f64, y: f64) -> LocalSpectrum {
        let t = self.tile as f64;
        // Tile k's window is centred on sample k·t + t/2, i.e. at continuous coordinate k·t + t/2 + ½.
        let (gx, gy) = ((x - 0.5) / t - 0.5, (y - 0.5) / t - 0.5);
        let (x0, y0) = (gx.floor(), gy.floor());
        let (fx, fy) = (gx - x0, gy - y0);
        let idx = |i: i64, n: usize, wrap: bool| if wrap { i.rem_euclid(n as i64) as usize } else { i.clamp(0, n as i64 - 1) as usize };
        let mut cov = [[0.0; 2]; 2];
        let mut contrast = 0.0;
        for (dx, wx) in [(0, 1.0 - fx), (1, fx)] {
            for (dy, wy) in [(0, 1.0 - fy), (1, fy)] {
                let i = idx(x0 as i64 + dx, self.tiles_x, self.wrap_x);
                let j = idx(y0 as i64 + dy, self.tiles_y, self.wrap_y);
                let s = &self.tiles[j * self.tiles_x + i];
                let w = wx * wy;
                for a in 0..2 {
                    for b in 0..2 {
                        cov[a][b] += w * s.cov[a][b];
                    }
                }
                contrast += w * s.contrast;
            }
        }
        LocalSpectrum { cov, contrast }
    }
}

/// Tile spectra of one image at the window sizes of [`LEVEL_TILES`], for lookups at a given window
/// (the pixel footprint's scale, [`FOOTPRINT_WINDOW`]).
///
/// A level of window σ is the texture seen through a pixel of side `σ / FOOTPRINT_WINDOW` texels: each bin is
/// weighted by the pixel's box response `sinc(Ω·side)` besides the texture's own reconstruction, and the
/// spectrum stops at the pixel's Nyquist band (`|Ω| ≤ ½ / side`): what the image's pixels can hold (the image's
/// local spectrum is measured on pixel samples). Without this a texture with sharp edges at 1.6 texels per
/// pixel kept its 0.5–0.8 cycles per pixel, where amplitude-weighted moments of edges are largest.
#[derive(Debug)]
pub struct SpectrumPyramid {
    /// One table per entry of [`LEVEL_TILES`], through the pixel of that level. Lookups without a footprint use
    /// the texture alone at the widest window ([`TileSpectra::compute_with_noise`], built on its own).
    pub levels: Vec<TileSpectra>,
}

impl SpectrumPyramid {
    /// Every level of [`TileSpectra::compute_with_noise`] (same arguments).
    pub fn compute_with_noise(
        width: usize,
        height: usize,
        wrap_x: bool,
        wrap_y: bool,
        texel: impl Fn(i64, i64) -> f64 + Sync,
        noise_var: impl Fn(i64, i64) -> f64 + Sync,
        transfer: impl Fn(f64) -> f64 + Sync,
    ) -> SpectrumPyramid {
        let levels = (0..LEVEL_TILES.len()).map(|k| Self::compute_level(k, width, height, wrap_x, wrap_y, &texel, &noise_var, &transfer)).collect();
        SpectrumPyramid { levels }
    }

    /// Level `k` (window σ = `LEVEL_TILES[k] / 2` texels) alone, as [`SpectrumPyramid::compute_with_noise`]
    /// builds it: for tables that build a level only when a lookup needs it ([`pyramid_lookup`]).
    #[allow(clippy::too_many_arguments)]
    pub fn compute_level(
        k: usize,
        width: usize,
        height: usize,
        wrap_x: bool,
        wrap_y: bool,
        texel: impl Fn(i64, i64) -> f64 + Sync,
        noise_var: impl Fn(i64, i64) -> f64 + Sync,
        transfer: impl Fn(f64) -> f64 + Sync,
    ) -> TileSpectra {
        let t = LEVEL_TILES[k];
        let side = t as f64 / 2.0 / FOOTPRINT_WINDOW;
        let through_pixel = |f: f64| if f.abs() <= 0.5 / side { transfer(f) * box_response(f * side) } else { 0.0 };
        TileSpectra::compute_tiled(width, height, wrap_x, wrap_y, &texel, &noise_var, through_pixel, CACHE_TEXELS, t)
    }

    /// Local spectrum at continuous texel coordinates `(x, y)` through a window of standard deviation
    /// `sigma` texels: interpolated linearly in `log₂ σ` between the two nearest levels (a convex
    /// combination: PSD), clamped to the levels' range (σ = 1 to 8 texels; a σ that is not positive and finite
    /// reads the finest).
    pub fn lookup(&self, x: f64, y: f64, sigma: f64) -> LocalSpectrum {
        pyramid_lookup(x, y, sigma, |k| &self.levels[k])
    }
}

/// [`SpectrumPyramid::lookup`] on levels handed out by `level(k)` (k < `LEVEL_TILES.len()`), which is called only
/// for the one or two levels the lookup reads.
pub fn pyramid_lookup<'a>(x: f64, y: f64, sigma: f64, level: impl Fn(usize) -> &'a TileSpectra) -> LocalSpectrum {
    let pos = (2.0 * sigma).log2() - (LEVEL_TILES[0] as f64).log2();
    let count = LEVEL_TILES.len();
    let last = (count - 1) as f64;
    let pos = if pos.is_nan() { 0.0 } else { pos.clamp(0.0, last) };
    let (k, f) = (pos.floor() as usize, pos - pos.floor());
    let a = level(k).lookup(x, y);
    if f == 0.0 || k + 1 >= count {
        return a;
    }
    let b = level(k + 1).lookup(x, y);
    let mix = |p: f64, q: f64| (1.0 - f) * p + f * q;
    let cov = [[mix(a.cov[0][0], b.cov[0][0]), mix(a.cov[0][1], b.cov[0][1])], [mix(a.cov[1][0], b.cov[1][0]), mix(a.cov[1][1], b.cov[1][1])]];
    LocalSpectrum { cov, contrast: mix(a.contrast, b.contrast) }
}

/// The window (σ in texels) at which a texture of `texels` texels per uv² (`W·H·|det M|`) is analysed at
/// `si`: [`FOOTPRINT_WINDOW`] pixel footprints (`si.footprint`, scene units) over the side of a texel on the
/// surface (`√(|∂p/∂u × ∂p/∂v| / texels)`). None where the footprint or the parametrisation is unknown.
pub fn footprint_window(si: &SurfaceInteraction, texels: f64) -> Option<f64> {
    if !(si.footprint > 0.0) || !(texels > 0.0) {
        return None;
    }
    let area = si.dp_du.cross(si.dp_dv).length() as f64;
    let side = (area / texels).sqrt();
    let sigma = FOOTPRINT_WINDOW * si.footprint as f64 / side;
    (sigma.is_finite() && sigma > 0.0).then_some(sigma)
}

/// A covariance of a signal `g(q)` re-expressed for `g(A p)` (`q = A p`): `Aᵀ Σ A` (TRAP 1 convention).
pub fn pull_back(sigma: &Mat2, a: &Mat2) -> Mat2 {
    linalg::congruence(sigma, a)
}

/// Maps a texture covariance in uv (cycles² per uv unit², in `si.uv`) to the shading frame's tangent axes
/// `(s, t)` (cycles² per scene unit², the spatial axes of `Covariance::texture`): a tangent offset
/// `δp = s δs + t δt` moves uv by `δuv = (JᵀJ)⁻¹Jᵀ δp`, `J = [∂p/∂u ∂p/∂v]`, so `Σ_st = Aᵀ Σ_uv A` with
/// `A = (JᵀJ)⁻¹Jᵀ[s t]`. None where the parametrisation is degenerate.
pub fn uv_to_shading(si: &SurfaceInteraction, sigma_uv: &Mat2) -> Option<Mat2> {
    let (du, dv) = (si.dp_du, si.dp_dv);
    let g = [[du.dot(du) as f64, du.dot(dv) as f64], [dv.dot(du) as f64, dv.dot(dv) as f64]];
    let gi = linalg::inverse(&g)?;
    if !gi.iter().flatten().all(|v| v.is_finite()) {
        return None;
    }
    let (s, t) = (si.sh_frame.s, si.sh_frame.t);
    let jt = [[du.dot(s) as f64, du.dot(t) as f64], [dv.dot(s) as f64, dv.dot(t) as f64]];
    let a = linalg::mul(&gi, &jt);
    Some(pull_back(sigma_uv, &a))
}

/// Spectrum of a product of independent textures (property 6: convolution of spectra): covariances add.
pub fn product(a: Option<Mat2>, b: Option<Mat2>) -> Option<Mat2> {
    match (a, b) {
        (Some(a), Some(b)) => Some(linalg::add(&a, &b)),
        (a, None) => a,
        (None, b) => b,
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use crate::frequency::operators::reflection::texture_cosine_covariance;
    use crate::math::{rgb, vec2, Color, Vec3};
    use crate::probe::measure::{amplitude, border_fraction, relative_frobenius};
    use crate::textures::bitmap::{Bitmap, FilterType, Quantisation, WrapMode};
    use crate::textures::checkerboard::{Checkerboard, CHECKERBOARD_MAX_HARMONIC};
    use crate::textures::{ColorParam, Texture, UvTransform};
    use std::sync::Arc;

    fn si_uv(u: f64, v: f64) -> SurfaceInteraction {
        SurfaceInteraction::at_point(Vec3::ZERO, Vec3::Z, vec2(u as f32, v as f32), 0.0, 0)
    }

    /// Windowed-FFT measurement of `f(x, y)` (real coordinates) around `(cx, cy)`: grid of `n²` points with
    /// spacing `step`, Gaussian window `sigma`, amplitude covariance minus the window's (the procedure of
    /// [`windowed_spectrum`], done independently on the renderer's `eval`).
    /// Moments are taken over the bins with `|Ω_i| ≤ band` (the texel Nyquist band for bitmaps: bilinear
    /// reconstruction's replicas above it are not part of the texture's spectrum by definition).
    fn measure_eval(f: impl Fn(f64, f64) -> f64, cx: f64, cy: f64, step: f64, n: usize, sigma: f64, band: f64) -> Mat2 {
        let grid = Grid::new([n, n], [step * n as f64 / 2.0; 2]);
        let data = grid.sample(|p| {
            let w = (-(p[0] * p[0] + p[1] * p[1]) / (2.0 * sigma * sigma)).exp();
            w * f(cx + p[0], cy + p[1])
        });
        assert!(border_fraction(&grid, &data, [true, true]) < 1e-3);
        let amp = amplitude(&grid, &data);
        let (mut tot, mut m) = (0.0, [[0.0; 2]; 2]);
        for (k, a) in amp.iter().enumerate() {
            let idx = grid.index(k);
            let f = [grid.freq(0, idx[0]), grid.freq(1, idx[1])];
            if f[0].abs() <= band && f[1].abs() <= band {
                tot += a;
                for i in 0..2 {
                    for j in 0..2 {
                        m[i][j] += a * f[i] * f[j];
                    }
                }
            }
        }
        let w = gaussian_window_variance(sigma);
        linalg::psd_clamp(&[[m[0][0] / tot - w, m[0][1] / tot], [m[1][0] / tot, m[1][1] / tot - w]])
    }

    #[test]
    fn gaussian_blob_has_its_global_spectrum_anywhere_on_it() {
        // A Gaussian blob is its own local spectrum under a Gaussian window, at any offset from its centre:
        // the bilinear lookup's spectrum is exp(−2π²σ²Ω²)·sinc²(Ω) per axis within the texel band, whose
        // covariance the oracle integrates numerically (midpoint rule, independent of the FFT path).
        for sigma in [22.17f64, 4.0] {
            let size = 256u32;
            let c = size as f64 / 2.0;
            let bmp = grey_bitmap(size, size, |x, y| (-((x - c).powi(2) + (y - c).powi(2)) / (2.0 * sigma * sigma)).exp(), UvTransform::IDENTITY);
            let expect = blob_variance(sigma) * (size as f64).powi(2);
            for off in [0.0, 1.0, 2.0, 3.0] {
                // Along u the point is `off` σ from the centre; along v at the centre.
                let (x, y) = (c + off * sigma, c);
                let l = bmp.local_spectrum(&si_uv(x / size as f64, y / size as f64)).unwrap();
                let (ru, rv) = (l.cov[0][0] / expect, l.cov[1][1] / expect);
                println!("σ {sigma}, offset {off}σ: Σ_uu/expected {ru:.4}, Σ_vv/expected {rv:.4}");
                // 3%: the tile interpolation is exact for this field (every tile measures the same), what is
                // left is the window's overlap with the tent's curvature away from DC (measured ≤ 1%).
                assert!((ru - 1.0).abs() < 0.03 && (rv - 1.0).abs() < 0.03, "σ {sigma} offset {off}: {ru} {rv}");
            }
        }
    }

    /// The analytic covariance (cycles² per texel², per axis) of a Gaussian blob of std `sigma` texels seen
    /// through bilinear lookup within the texel band: moments of `exp(−2π²σ²Ω²)·sinc²(Ω)` on |Ω| ≤ ½,
    /// integrated by the midpoint rule (independent of the FFT path).
    pub(crate) fn blob_variance(sigma: f64) -> f64 {
        let n = 20000;
        let (mut tot, mut sec) = (0.0, 0.0);
        for k in 0..n {
            let f = -0.5 + (k as f64 + 0.5) / n as f64;
            let g = (-2.0 * PI * PI * sigma * sigma * f * f).exp() * tent_response(f);
            tot += g;
            sec += g * f * f;
        }
        sec / tot
    }

    #[test]
    fn quantised_gaussian_blob_measures_its_true_spectrum() {
        // The blob of the test above stored as 8- and 16-bit integers (raw and sRGB-encoded): rounding adds
        // white noise whose flat power floor would dominate the second moment where the blob is weak. With
        // the floor removed each offset 0–3σ must measure the analytic spectrum within 5% at 16 bits (noise-free:
        // ≤ 3%, see above; measured ≤ 1.1%). At 8 bits the white model does not hold: the rounding of a smooth
        // blob 1–3 steps high is a coherent ring pattern (3σ off centre a sawtooth of ~0.4 cycles per texel
        // along u), a spectral line no floor removes, so 8 bits is only required to improve on the raw
        // measurement everywhere (a 5%/10% bound failed there: up to 68× along u at 3σ, raw data).
        // Deterministic data: no confidence level.
        let (size, sigma) = (256u32, 22.17f64);
        let c = size as f64 / 2.0;
        let expect = blob_variance(sigma) * (size as f64).powi(2);
        let blob = |x: f64, y: f64| (-((x - c).powi(2) + (y - c).powi(2)) / (2.0 * sigma * sigma)).exp();
        let mut failures = Vec::new();
        for bits in [16u32, 8] {
            for srgb in [false, true] {
                let m = ((1u64 << bits) - 1) as f64;
                let store = |v: f64| {
                    let e = if srgb { crate::math::color::linear_to_srgb(v as f32) as f64 } else { v };
                    let q = ((e * m).round() / m) as f32;
                    if srgb {
                        crate::math::color::srgb_to_linear(q) as f64
                    } else {
                        q as f64
                    }
                };
                let plain = grey_bitmap(size, size, |x, y| store(blob(x, y)), UvTransform::IDENTITY);
                let fixed = grey_bitmap(size, size, |x, y| store(blob(x, y)), UvTransform::IDENTITY)
                    .with_quantisation(Some(Quantisation { bits, srgb }));
                for off in [0.0, 1.0, 2.0, 3.0] {
                    let si = si_uv((c + off * sigma) / size as f64, c / size as f64);
                    let before = plain.local_spectrum(&si).unwrap().cov[0][0] / expect;
                    let l = fixed.local_spectrum(&si).unwrap();
                    let (ru, rv) = (l.cov[0][0] / expect, l.cov[1][1] / expect);
                    println!("{bits} bit (srgb {srgb}), offset {off}σ: without floor Σ_uu/expected {before:.3}; with: Σ_uu {ru:.4}, Σ_vv {rv:.4}");
                    let bad = if bits == 16 {
                        (ru - 1.0).abs() >= 0.05 || (rv - 1.0).abs() >= 0.05
                    } else {
                        let b = plain.local_spectrum(&si).unwrap().cov;
                        let (bu, bv) = (b[0][0] / expect, b[1][1] / expect);
                        (ru - 1.0).abs() >= (bu - 1.0).abs() || (rv - 1.0).abs() >= (bv - 1.0).abs()
                    };
                    if bad {
                        failures.push(format!("{bits} bit srgb {srgb} offset {off}: {ru} {rv}"));
                    }
                }
            }
        }
        assert!(failures.is_empty(), "{failures:?}");
    }

    #[test]
    fn float_textures_have_no_quantisation_floor() {
        // Float data (off the 8/16-bit grids) is detected as unquantised, integer data by its grid; a float
        // bitmap's spectrum is bit-identical whether or not the noise path is asked for with zero noise.
        let float = [0.1f32, 0.123456, 0.5];
        assert_eq!(Quantisation::detect(float.iter().copied()), None);
        assert_eq!(Quantisation::detect([0.0f32, 1.0, 17.0 / 255.0].into_iter()), Some(8));
        assert_eq!(Quantisation::detect([0.0f32, 1.0, 17.0 / 255.0, 1000.0 / 65535.0].into_iter()), Some(16));
        let f = |x: i64, y: i64| 0.5 + 0.3 * ((x as f64) * 0.2).sin() * ((y as f64) * 0.13).cos();
        let a = windowed_spectrum(f, |_, _| 0.0, 40, 40, 96, 8.0, tent_response);
        let b = TileSpectra::compute(80, 80, true, true, f, tent_response);
        let c = TileSpectra::compute_with_noise(80, 80, true, true, f, |_, _| 0.0, tent_response);
        assert_eq!(b.tiles, c.tiles);
        assert_eq!(a, b.tiles[2 * 5 + 2]);
    }

    #[test]
    fn planned_patch_amplitude_equals_the_probe_measurement() {
        // The table's FFT (one plan, all lines of an axis per call) against probe::measure::amplitude on a random
        // patch of the table's size: the same transform, and moduli (√(re² + im²) against libm's hypot, each
        // within about an ulp of the exact one) within 2 ulps.
        let win = Window::new(6 * TILE, TILE as f64 / 2.0, tent_response);
        let data: Vec<f64> = (0..win.grid.len()).map(|k| hash(k as i64, 3) - 0.3).collect();
        let (ours, probe) = (win.amplitude(&data), crate::probe::measure::amplitude(&win.grid, &data));
        assert_eq!(ours.len(), probe.len());
        let mut differ = 0;
        for (a, b) in ours.iter().zip(&probe) {
            assert!((a - b).abs() <= 2.0 * f64::EPSILON * b.abs(), "{a} against {b}");
            differ += (a != b) as usize;
        }
        // Most moduli are equal: a different transform would change nearly all of them.
        assert!(differ * 4 < ours.len(), "{differ} of {} moduli differ", ours.len());
    }

    /// The measurement over every bin of the full transform (the table's definition before it skipped the
    /// bins of zero response): the oracle of the band-restricted one.
    fn all_bins_spectrum(win: &Window, f: impl Fn(i64, i64) -> f64, noise_var: impl Fn(i64, i64) -> f64, cx: i64, cy: i64) -> LocalSpectrum {
        let n = win.grid.n[0];
        let (mut sw, mut s1, mut s2, mut floor, mut noise_mean) = (0.0, 0.0, 0.0, 0.0, 0.0);
        let mut data = Vec::new();
        for (i, &ox) in win.offsets.iter().enumerate() {
            for (j, &oy) in win.offsets.iter().enumerate() {
                let w = win.weights[i * n + j];
                let (v, nv) = (f(cx + ox, cy + oy), noise_var(cx + ox, cy + oy));
                sw += w;
                s1 += w * v;
                s2 += w * v * v;
                floor += w * w * nv;
                noise_mean += w * nv;
                data.push(w * v);
            }
        }
        let mut amp = win.amplitude(&data);
        if floor > 0.0 {
            let threshold = floor * (amp.len() as f64).ln();
            for a in amp.iter_mut() {
                let p = *a * *a;
                *a = if p > threshold { (p - floor).sqrt() } else { 0.0 };
            }
        }
        let (mut total, mut m) = (0.0, [[0.0; 2]; 2]);
        for (k, a) in amp.iter().enumerate() {
            let idx = [k / n, k % n];
            let a = a * win.resp[idx[0]] * win.resp[idx[1]];
            let f = [win.freqs[idx[0]], win.freqs[idx[1]]];
            total += a;
            for i in 0..2 {
                for j in 0..2 {
                    m[i][j] += a * f[i] * f[j];
                }
            }
        }
        let mean = s1 / sw;
        let var = (s2 / sw - mean * mean - noise_mean / sw).max(0.0);
        let contrast = if mean.abs() > 0.0 { (2.0 * var).sqrt() / mean.abs() } else { 0.0 };
        if !(total > 0.0) {
            return LocalSpectrum { cov: [[0.0; 2]; 2], contrast };
        }
        let w = win.window_var;
        let c = [[m[0][0] / total - w, m[0][1] / total], [m[1][0] / total, m[1][1] / total - w]];
        LocalSpectrum { cov: linalg::psd_clamp(&c), contrast }
    }

    #[test]
    fn band_amplitude_equals_the_full_transform() {
        // Every window of the tables (the widest through the texture's response, each pyramid level through
        // its pixel, whose Nyquist cut zeroes most bins of the wide levels): the band's amplitudes equal the
        // full 2D transform's at the same bins, and the measured spectrum equals the one summed over every bin,
        // bit for bit, with and without quantisation noise, on smooth and on random patches.
        let mut windows = vec![(Window::new(6 * TILE, TILE as f64 / 2.0, tent_response), 6 * TILE)];
        for &t in LEVEL_TILES.iter() {
            let side = t as f64 / 2.0 / FOOTPRINT_WINDOW;
            let through_pixel = |f: f64| if f.abs() <= 0.5 / side { tent_response(f) * box_response(f * side) } else { 0.0 };
            windows.push((Window::new(6 * t, t as f64 / 2.0, through_pixel), 6 * t));
        }
        // The wide levels skip most columns (the point of the band).
        assert_eq!(windows[4].0.band.len(), 25);
        assert_eq!(windows[3].0.band.len(), 25);
        let smooth = |x: i64, y: i64| 0.5 + 0.3 * ((x as f64) * 0.21).sin() * ((y as f64) * 0.13).cos();
        let rough = |x: i64, y: i64| 0.2 + 0.6 * hash(x, y);
        let noise = |x: i64, y: i64| 1e-4 * (1.0 + (x.rem_euclid(7) + y.rem_euclid(5)) as f64);
        for (win, n) in &windows {
            let data: Vec<f64> = (0..n * n).map(|k| hash(k as i64, 5) - 0.4).collect();
            let full = win.amplitude(&data);
            let mut s = PatchScratch::new(win);
            s.data.extend(data.iter().map(|&v| Complex::new(v, 0.0)));
            win.band_amplitude(&mut s);
            let k = win.band.len();
            for (ii, &i) in win.band.iter().enumerate() {
                for (jj, &j) in win.band.iter().enumerate() {
                    assert_eq!(s.amp[ii * k + jj].to_bits(), full[i * n + j].to_bits(), "n {n}, bin ({i}, {j})");
                }
            }
            for (cx, cy) in [(40, 40), (3, 77)] {
                for tex in [&smooth as &dyn Fn(i64, i64) -> f64, &rough] {
                    let noisy = columns_of(win, |x, y| (tex(x, y), noise(x, y)));
                    assert_eq!(windowed_spectrum_with(win, &mut s, noisy, cx, cy), all_bins_spectrum(win, tex, noise, cx, cy), "n {n}");
                    let clean = columns_of(win, |x, y| (tex(x, y), 0.0));
                    assert_eq!(windowed_spectrum_with(win, &mut s, clean, cx, cy), all_bins_spectrum(win, tex, |_, _| 0.0, cx, cy), "n {n}");
                }
            }
        }
    }

    #[test]
    fn tables_built_on_one_or_three_threads_are_equal() {
        // Several cache bands and tile chunks: the tiles are claimed by whichever thread is free, and must come
        // out the same, bit for bit, and in the same order, as on one thread.
        let (w, h) = (70usize, 45usize);
        let f = |x: i64, y: i64| 0.4 + 0.3 * hash(x.clamp(0, w as i64 - 1), y.clamp(0, h as i64 - 1));
        let noise = |x: i64, y: i64| 1e-4 * (1.0 + (x.rem_euclid(7) + y.rem_euclid(5)) as f64);
        let build = |threads| {
            let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
            pool.install(|| TileSpectra::compute_tiled(w, h, false, true, f, noise, tent_response, 2500, 4))
        };
        let (one, three) = (build(1), build(3));
        assert_eq!(one.tiles.len(), 18 * 12);
        assert_eq!(one.tiles, three.tiles);
    }

    #[test]
    fn a_table_build_uses_the_cores_of_workers_blocked_on_it() {
        // Two pool workers read one lazily built table (the tracer's `OnceLock` levels): the second blocks on the
        // lock, so the build must run on a thread of its own beside the first. 64 items of 2 ms claimed one at a
        // time: the helper thread, started at once, takes none of them with a probability far below 1e-9.
        let pool = rayon::ThreadPoolBuilder::new().num_threads(2).build().unwrap();
        let table = std::sync::OnceLock::new();
        let ids = std::sync::Mutex::new(std::collections::HashSet::new());
        let built = pool.install(|| {
            rayon::broadcast(|_| {
                table
                    .get_or_init(|| {
                        parallel_map(64, 1, || (), |_, k| {
                            ids.lock().unwrap().insert(std::thread::current().id());
                            std::thread::sleep(std::time::Duration::from_millis(2));
                            k
                        })
                    })
                    .len()
            })
        });
        assert_eq!(built, vec![64, 64]);
        assert_eq!(table.get().unwrap(), &(0..64).collect::<Vec<_>>());
        assert_eq!(ids.lock().unwrap().len(), 2);
    }

    #[test]
    fn cached_tiles_equal_the_direct_patch_measurement() {
        // Texels and noise are cached per band of tile rows: every tile (border tiles of a clamped,
        // non-square image, several bands) must equal windowed_spectrum on the closures, bit for bit.
        let (w, h) = (70usize, 45usize);
        let f = |x: i64, y: i64| {
            let (x, y) = (x.clamp(0, w as i64 - 1), y.clamp(0, h as i64 - 1));
            0.4 + 0.3 * hash(x, y) + 0.2 * ((x as f64) * 0.3).sin()
        };
        let noise = |x: i64, y: i64| 1e-4 * (1.0 + (x.rem_euclid(7) + y.rem_euclid(5)) as f64);
        let cached = TileSpectra::compute_cached(w, h, false, false, f, noise, tent_response, 2500);
        assert_eq!(cached.tiles.len(), 5 * 3);
        for ty in 0..3 {
            for tx in 0..5 {
                let direct = windowed_spectrum(f, noise, (tx * TILE + TILE / 2) as i64, (ty * TILE + TILE / 2) as i64, 6 * TILE, TILE as f64 / 2.0, tent_response);
                assert_eq!(cached.tiles[ty * 5 + tx], direct, "tile ({tx}, {ty})");
            }
        }
        let whole = TileSpectra::compute_with_noise(w, h, false, false, f, noise, tent_response);
        assert_eq!(whole.tiles, cached.tiles);
    }

    fn grey_bitmap(w: u32, h: u32, f: impl Fn(f64, f64) -> f64, to_uv: UvTransform) -> Bitmap {
        let texels = (0..w * h).map(|k| Color::splat(f((k % w) as f64 + 0.5, (k / w) as f64 + 0.5) as f32)).collect();
        Bitmap::new(w, h, texels, FilterType::Bilinear, WrapMode::Repeat, to_uv)
    }

    #[test]
    fn checkerboard_spectrum_matches_the_band_limited_fft_of_its_eval() {
        // Checkerboard::eval sampled over 4×4 periods (periodic: no window needed), 128 samples per period,
        // moments of |FFT| over the bins up to the documented harmonic; with and without a to_uv scale.
        // Aliasing of the ≥ 128th harmonics is < 1%: tolerance 2%.
        for scale in [1.0f32, 3.0] {
            let to_uv = UvTransform([[scale, 0.0, 0.0], [0.0, scale, 0.0]]);
            let c = Checkerboard { color0: rgb(0.9, 0.8, 0.7), color1: Color::splat(0.1), to_uv };
            let (n, periods) = (512usize, 4.0 / scale as f64);
            let grid = Grid::new([n, n], [periods / 2.0; 2]);
            let off = 0.37 * grid.step(0);
            let data = grid.sample(|p| {
                let e = c.eval(&si_uv(p[0] + off, p[1] + off));
                ((e.r + e.g + e.b) / 3.0) as f64
            });
            let amp = amplitude(&grid, &data);
            let band = (CHECKERBOARD_MAX_HARMONIC as f64 + 0.5) * scale as f64;
            let (mut tot, mut m) = (0.0, [[0.0; 2]; 2]);
            for (k, a) in amp.iter().enumerate() {
                let idx = grid.index(k);
                let f = [grid.freq(0, idx[0]), grid.freq(1, idx[1])];
                if f[0].abs() <= band && f[1].abs() <= band {
                    tot += a;
                    for i in 0..2 {
                        for j in 0..2 {
                            m[i][j] += a * f[i] * f[j];
                        }
                    }
                }
            }
            let m = linalg::scale(&m, 1.0 / tot);
            let p = c.spectrum(&si_uv(0.3, 0.6)).unwrap();
            let err = relative_frobenius(&m, &p);
            println!("checkerboard ×{scale}: measured {m:?} predicted {p:?} error {err:.4}");
            assert!(err < 0.02, "error {err}");
        }
        let flat = Checkerboard { color0: Color::splat(0.3), color1: Color::splat(0.3), to_uv: UvTransform::IDENTITY };
        assert!(flat.spectrum(&si_uv(0.2, 0.2)).is_none());
    }

    #[test]
    fn bitmap_cosine_matches_the_analytic_spectrum_and_its_eval() {
        // A 256×128 bitmap 0.5 + 0.25 cos(2π f·x) (f in cycles per texel), looked up through an anisotropic
        // sheared to_uv. Oracle 1 (analytic): frequency in uv Aᵀf, A = diag(W, H)·M, weight a/(1+a) with
        // a = 0.5 attenuated by bilinear interpolation's sinc²(f_x)·sinc²(f_y) (texture_cosine_covariance). Oracle 2: Bitmap::eval windowed (σ = TILE/2 texels, in uv)
        // and FFT'd around off-tile-centre points. Lines are ≥ 3 window bandwidths from DC: 3%.
        // Whole cycles per image (38 and −9), so the repeated texture has no seam.
        let f = [38.0 / 256.0, -9.0 / 128.0];
        let m = [[0.8f32, 0.3, 0.1], [-0.2, 1.7, 0.0]];
        let b = grey_bitmap(256, 128, |x, y| 0.5 + 0.25 * (2.0 * PI * (f[0] * x + f[1] * y)).cos(), UvTransform(m));
        let a = [[256.0 * m[0][0] as f64, 256.0 * m[0][1] as f64], [128.0 * m[1][0] as f64, 128.0 * m[1][1] as f64]];
        let f_uv = [a[0][0] * f[0] + a[1][0] * f[1], a[0][1] * f[0] + a[1][1] * f[1]];
        let analytic = texture_cosine_covariance(0.5 * tent_response(f[0]) * tent_response(f[1]), f_uv);
        for (u, v) in [(0.31, 0.47), (0.52, 0.13)] {
            let p = b.spectrum(&si_uv(u, v)).unwrap();
            let e1 = relative_frobenius(&p, &analytic);
            // σ = 8 texels in texel space is an ellipse in uv: measure in texel coordinates q = A·uv + c
            // (the window is defined there) by sampling eval at uv = A⁻¹(q − c).
            let ai = linalg::inverse(&a).unwrap();
            let c = [256.0 * m[0][2] as f64, 128.0 * m[1][2] as f64];
            let q0 = [a[0][0] * u + a[0][1] * v + c[0], a[1][0] * u + a[1][1] * v + c[1]];
            let eval_q = |x: f64, y: f64| {
                let (dx, dy) = (x - c[0], y - c[1]);
                let uv = [ai[0][0] * dx + ai[0][1] * dy, ai[1][0] * dx + ai[1][1] * dy];
                b.eval(&si_uv(uv[0], uv[1])).r as f64
            };
            let mq = measure_eval(eval_q, q0[0], q0[1], 0.5, 128, TILE as f64 / 2.0, 0.5);
            let measured = pull_back(&mq, &a);
            let e2 = relative_frobenius(&measured, &p);
            println!("bitmap cosine at ({u}, {v}): spectrum {p:?} analytic {analytic:?} eval-measured {measured:?}: {e1:.4} {e2:.4}");
            assert!(e1 < 0.03 && e2 < 0.03, "errors {e1} {e2}");
        }
    }

    /// Deterministic white noise in [0, 1).
    fn hash(x: i64, y: i64) -> f64 {
        let mut h = (x as u64).wrapping_mul(0x9E3779B97F4A7C15) ^ (y as u64).wrapping_mul(0xC2B2AE3D27D4EB4F);
        h ^= h >> 31;
        h = h.wrapping_mul(0xBF58476D1CE4E5B9);
        h ^= h >> 29;
        (h >> 11) as f64 / (1u64 << 53) as f64
    }

    #[test]
    fn bitmap_noise_spectrum_follows_the_local_content() {
        // 256×128: smooth noise (blurred white noise, σ = 1.5 texels) on the left half, 2× coarser
        // (σ = 3) on the right. At points inside each half (between tile centres) the interpolated tile
        // spectrum is compared with Bitmap::eval measured there (σ = TILE/2 window, half-texel samples).
        // Speckle of a noise spectrum and the interpolation between tiles make this a statistical
        // comparison: tolerance 10% (whitened Frobenius; observed ≤ 5.5%), and the halves must differ by > 3×.
        let blur = |x: f64, y: f64, s: f64| {
            let r = (3.0 * s).ceil() as i64;
            let (mut sum, mut wsum) = (0.0, 0.0);
            for j in -r..=r {
                for i in -r..=r {
                    let (xi, yi) = (x.floor() as i64 + i, y.floor() as i64 + j);
                    let w = (-((i * i + j * j) as f64) / (2.0 * s * s)).exp();
                    sum += w * hash(xi.rem_euclid(256), yi.rem_euclid(128));
                    wsum += w;
                }
            }
            sum / wsum
        };
        let b = grey_bitmap(256, 128, |x, y| 0.5 + 2.0 * (blur(x, y, if x < 128.0 { 1.5 } else { 3.0 }) - 0.5), UvTransform::IDENTITY);
        let mut traces = Vec::new();
        for (x, y) in [(60.0, 44.0), (70.0, 90.0), (190.0, 40.0), (200.0, 100.0)] {
            let p = b.spectrum(&si_uv(x / 256.0, y / 128.0)).unwrap();
            let mq = measure_eval(|qx, qy| b.eval(&si_uv(qx / 256.0, qy / 128.0)).r as f64, x, y, 0.5, 128, TILE as f64 / 2.0, 0.5);
            let measured = pull_back(&mq, &linalg::diag([256.0, 128.0]));
            let err = crate::probe::measure::whitened_error(&Grid::new([128, 128], [32.0; 2]), &mq, &pull_back(&p, &linalg::diag([1.0 / 256.0, 1.0 / 128.0])));
            println!("noise at ({x}, {y}): spectrum {p:?} eval-measured {measured:?} error {err:.3}");
            assert!(err < 0.10, "error {err}");
            traces.push(linalg::trace(&p));
        }
        assert!(traces[0].min(traces[1]) > 3.0 * traces[2].max(traces[3]), "fine half vs coarse half: {traces:?}");
    }

    /// `1 + a cos(2π f·uv)` with its analytic spectrum (the oracle for the parametrisation map only).
    #[derive(Debug)]
    struct CosineTexture {
        a: f64,
        f: [f64; 2],
    }
    impl Texture for CosineTexture {
        fn eval(&self, si: &SurfaceInteraction) -> Color {
            let ph = 2.0 * PI * (self.f[0] * si.uv.x as f64 + self.f[1] * si.uv.y as f64);
            Color::splat((1.0 + self.a * ph.cos()) as f32)
        }
        fn mean(&self) -> Color {
            Color::WHITE
        }
        fn local_spectrum(&self, _: &SurfaceInteraction) -> Option<LocalSpectrum> {
            Some(LocalSpectrum { cov: texture_cosine_covariance(self.a, self.f), contrast: self.a })
        }
    }

    #[test]
    fn uv_covariance_maps_to_the_shading_frame_through_the_parametrisation() {
        // A plane parametrised by p = J uv (J sheared, 2.5 and 0.4 units per uv unit), shading frame s = x,
        // t = y. The texture seen as a function of the position is measured through ColorParam's texture
        // eval at uv(p) = J⁻¹ p, and compared with ColorParam::spectrum (uv covariance through uv_to_shading).
        let f = [3.0, 1.0];
        let b: Arc<dyn Texture> = Arc::new(CosineTexture { a: 0.4, f });
        let param = ColorParam::Texture(b.clone());
        let j = [[2.5, 0.6], [0.0, 0.4]];
        let ji = linalg::inverse(&j).unwrap();
        let mut si = si_uv(0.4, 0.6);
        si.dp_du = Vec3 { x: j[0][0] as f32, y: j[1][0] as f32, z: 0.0 };
        si.dp_dv = Vec3 { x: j[0][1] as f32, y: j[1][1] as f32, z: 0.0 };
        let predicted = param.spectrum(&si).unwrap();
        let p0 = [j[0][0] * 0.4 + j[0][1] * 0.6, j[1][0] * 0.4 + j[1][1] * 0.6];
        let eval_p = |x: f64, y: f64| {
            let uv = [ji[0][0] * x + ji[0][1] * y, ji[1][0] * x + ji[1][1] * y];
            param.eval(&si_uv(uv[0], uv[1])).r as f64
        };
        // Window of a few periods along the finest direction of the pattern, in scene units.
        let sigma = 0.4;
        let measured = measure_eval(eval_p, p0[0], p0[1], sigma / 16.0, 256, sigma, f64::INFINITY);
        // A single line: exact up to the window's leakage, 2%.
        let err = relative_frobenius(&measured, &predicted);
        println!("shading frame: predicted {predicted:?} measured {measured:?} error {err:.4}");
        assert!(err < 0.02, "error {err}");
        // Using uv directly (no parametrisation) is rejected.
        assert!(relative_frobenius(&measured, &b.spectrum(&si).unwrap()) > 0.5);
    }
}
