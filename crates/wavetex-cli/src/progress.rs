//! indicatif progress bars for the pipeline's stages, on standard error.

use std::sync::Mutex;

use indicatif::{ProgressBar, ProgressStyle};
use wavetex::Progress;

/// One bar per stage; each finished stage leaves a line with its duration.
pub struct Bars {
    current: Mutex<Option<ProgressBar>>,
    quiet: bool,
}

impl Bars {
    /// Bars on standard error (`quiet`: none at all).
    pub fn new(quiet: bool) -> Self {
        Self {
            current: Mutex::new(None),
            quiet,
        }
    }
}

impl Progress for Bars {
    fn begin(&self, stage: &str, total: u64) {
        if self.quiet {
            return;
        }
        let bar = ProgressBar::new(total.max(1));
        let style =
            ProgressStyle::with_template("{spinner} {msg:<12} [{bar:30}] {pos}/{len} {elapsed}")
                .unwrap_or_else(|_| ProgressStyle::default_bar())
                .progress_chars("=> ");
        bar.set_style(style);
        bar.set_message(stage.to_string());
        bar.enable_steady_tick(std::time::Duration::from_millis(120));
        if let Ok(mut c) = self.current.lock() {
            *c = Some(bar);
        }
    }
    fn advance(&self, n: u64) {
        if let Ok(c) = self.current.lock() {
            if let Some(b) = c.as_ref() {
                b.inc(n);
            }
        }
    }
    fn end(&self, stage: &str, seconds: f64) {
        if let Ok(mut c) = self.current.lock() {
            if let Some(b) = c.take() {
                b.finish_and_clear();
            }
        }
        if !self.quiet {
            eprintln!("  {stage:<12} {seconds:>8.2} s");
        }
    }
    fn warn(&self, message: &str) {
        if self.quiet {
            return;
        }
        let line = format!("warning: {message}");
        match self.current.lock().ok().as_ref().and_then(|c| c.as_ref()) {
            Some(bar) => bar.suspend(|| eprintln!("{line}")),
            None => eprintln!("{line}"),
        }
    }
}
