//! Progress reporting: the pipeline announces stages and steps; the CLI shows them as bars.

/// Receives progress events. Implementations must be cheap and thread-safe.
pub trait Progress: Sync {
    /// A stage with `total` steps begins.
    fn begin(&self, stage: &str, total: u64);
    /// `n` steps of the current stage are done.
    fn advance(&self, n: u64);
    /// The current stage ended after `seconds`.
    fn end(&self, stage: &str, seconds: f64);
    /// Something accepted that looks like a mistake (a capture warning, already naming its
    /// file and field). The default ignores it; the CLI prints it unless `--quiet`.
    fn warn(&self, _message: &str) {}
}

/// Ignores all progress events.
#[derive(Debug, Clone, Copy, Default)]
pub struct NoProgress;

impl Progress for NoProgress {
    fn begin(&self, _: &str, _: u64) {}
    fn advance(&self, _: u64) {}
    fn end(&self, _: &str, _: f64) {}
}

/// Times stages and records them in order.
#[derive(Debug, Default, Clone)]
pub struct Stages {
    entries: Vec<(String, f64)>,
}

impl Stages {
    /// Runs `f` as stage `name`, reporting to `progress` and recording its duration.
    pub fn run<T>(
        &mut self,
        progress: &dyn Progress,
        name: &str,
        total: u64,
        f: impl FnOnce() -> T,
    ) -> T {
        progress.begin(name, total);
        let t = std::time::Instant::now();
        let out = f();
        let s = t.elapsed().as_secs_f64();
        progress.end(name, s);
        self.entries.push((name.to_string(), s));
        out
    }
    /// Recorded `(stage, seconds)` in order.
    pub fn entries(&self) -> &[(String, f64)] {
        &self.entries
    }
    /// As a map (stage -> seconds, summed over the runs of a stage of that name).
    pub fn to_map(&self) -> std::collections::BTreeMap<String, f64> {
        let mut m = std::collections::BTreeMap::new();
        for (name, s) in &self.entries {
            *m.entry(name.clone()).or_insert(0.0) += s;
        }
        m
    }
}
