//! A progress bar on stderr: fraction, samples per second and time left, redrawn at most
//! ten times a second.
use covtrace::integrators::Progress;
use std::io::Write;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Mutex;
use std::time::Instant;

pub struct Bar {
    enabled: bool,
    budget: Option<f64>,
    total: AtomicU64,
    done: AtomicU64,
    state: Mutex<(Instant, Instant)>,
}

impl Bar {
    pub fn new(enabled: bool, budget: Option<f64>) -> Bar {
        let now = Instant::now();
        Bar { enabled, budget, total: AtomicU64::new(0), done: AtomicU64::new(0), state: Mutex::new((now, now)) }
    }
    fn draw(&self, force: bool) {
        let Ok(mut st) = self.state.lock() else { return };
        let now = Instant::now();
        if !force && now.duration_since(st.1).as_secs_f64() < 0.1 {
            return;
        }
        st.1 = now;
        let elapsed = now.duration_since(st.0).as_secs_f64();
        let done = self.done.load(Ordering::Relaxed) as f64;
        let total = self.total.load(Ordering::Relaxed) as f64;
        let rate = done / elapsed.max(1e-9);
        let (frac, eta) = match self.budget {
            Some(b) => ((elapsed / b).min(1.0), (b - elapsed).max(0.0)),
            None if total > 0.0 => (done / total, (total - done) / rate.max(1e-9)),
            None => (0.0, 0.0),
        };
        let width = 30;
        let filled = (frac * width as f64).round() as usize;
        let bar: String = "#".repeat(filled.min(width)) + &"-".repeat(width - filled.min(width));
        let mut err = std::io::stderr().lock();
        let _ = write!(
            err,
            "\r[{}] {:5.1}%  {:8.3} Msamples/s  elapsed {:6.1}s  left {:6.1}s ",
            bar,
            frac * 100.0,
            rate / 1e6,
            elapsed,
            eta
        );
        let _ = err.flush();
    }
}

impl Progress for Bar {
    fn start(&self, total: Option<u64>) {
        self.total.store(total.unwrap_or(0), Ordering::Relaxed);
        if let Ok(mut st) = self.state.lock() {
            *st = (Instant::now(), Instant::now());
        }
    }
    fn advance(&self, samples: u64) {
        self.done.fetch_add(samples, Ordering::Relaxed);
        if self.enabled {
            self.draw(false);
        }
    }
    fn finish(&self) {
        if self.enabled {
            self.draw(true);
            eprintln!();
        }
    }
}
