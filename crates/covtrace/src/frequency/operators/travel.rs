//! Travel in free space (§3.3.1).
use crate::frequency::covariance::{Covariance, U, V, X, Y};
use crate::frequency::linalg;

impl Covariance {
    /// Travel of `d` along the central ray, eq. 4.14–4.15 (primal 3.23: `l'(x, θ) = l(x − dθ, θ)`).
    pub fn travel(&mut self, d: f64) {
        let mut a = linalg::identity::<5>();
        a[X][U] = -d;
        a[Y][V] = -d;
        self.apply_primal(&a);
    }
}
