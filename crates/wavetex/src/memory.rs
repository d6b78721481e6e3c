//! The memory budget of a build (`wavetex build --memory`), and the byte counts every
//! memory option of the CLI parses ([`parse_bytes`]: also `--max-memory`).
//!
//! What it bounds today: whether the capture's decoded images are held for the whole build.
//! They are when they take at most [`HELD_IMAGES_SHARE`] of the budget (measured by
//! [`wavetex_capture::capture::decoded_image_bytes`]); otherwise every view is decoded where it
//! is used (unwrapping, and the residual's re-solve) and dropped, so at most one view per worker
//! thread is decoded at a time ([`wavetex_capture::View::images`]). And the views unwrapped or
//! re-solved at one time may take [`VIEW_WORK_SHARE`] of it together
//! ([`wavetex_capture::unwrap::view_work_bytes`] each: the sub-sample raster dominates): fewer
//! views than worker threads are processed at once when they would take more. Either way the
//! model is the same, byte for byte. And the build's arrays of one value per texel and view
//! ([`wavetex_capture::unwrap::TEXEL_VIEW_PEAK_BYTES`] each at their peak, the residual's
//! coding) may take [`texel_view_bytes`] in memory: the `wavetex` binary spills large blocks
//! past half the budget to scratch files (its allocator, `wavetex-cli/src/spill.rs`) and lets
//! them take the scratch folder's free space besides; a build whose atlas would need more is
//! refused once the atlas is laid out, before any view is unwrapped, with the counts and what
//! to change ([`wavetex_capture::unwrap::check_texel_view_budget`]). The views' operators
//! kept between the solves of the views ([`wavetex_capture::ViewOperators`]) take at most
//! [`operator_cache_bytes`]; they change the time of a build, never its bytes. The default budget
//! ([`default_budget`]) heeds the limit of the process's control group ([`cgroup_limit`]).
//!
//! ```
//! use wavetex::memory::{held_image_bytes, parse_bytes};
//! assert_eq!(parse_bytes("8G").unwrap(), 8 << 30);
//! assert_eq!(parse_bytes("16Gi").unwrap(), 16 << 30);
//! assert_eq!(held_image_bytes(parse_bytes("1G").unwrap()), 256 << 20);
//! ```

/// Divisor of the budget that decoded images may take and still be held (a quarter: the rest
/// is left to the texel-view store and the stages' working arrays).
pub const HELD_IMAGES_SHARE: u64 = 4;

/// Divisor of the budget that the views in flight may take together (a half).
pub const VIEW_WORK_SHARE: u64 = 2;

/// The bytes the views in flight may take under `budget`
/// ([`wavetex_capture::ReadParams::max_view_work_bytes`]).
pub fn view_work_bytes(budget: u64) -> u64 {
    budget / VIEW_WORK_SHARE
}

/// Divisor of the views-in-flight bytes that the views' kept operators may take
/// ([`operator_cache_bytes`]).
pub const OPERATOR_CACHE_SHARE: u64 = 8;

/// Most bytes of kept operators whatever the budget.
pub const MAX_OPERATOR_CACHE_BYTES: u64 = 1 << 30;

/// The most bytes a build may keep of its views' operators between the solves of the views
/// ([`wavetex_capture::ViewOperators`]), given the bytes its views in flight may take
/// ([`wavetex_capture::ReadParams::max_view_work_bytes`]): an eighth of them (a sixteenth of
/// `--memory`), at most [`MAX_OPERATOR_CACHE_BYTES`]. Within that, the cache takes no more
/// than an eighth of the build's estimated peak, or 64 MiB
/// ([`wavetex_capture::ViewOperators::fit_to_store`]), and the build drops it once the
/// residual has been re-solved.
pub fn operator_cache_bytes(view_work_bytes: u64) -> u64 {
    (view_work_bytes / OPERATOR_CACHE_SHARE).min(MAX_OPERATOR_CACHE_BYTES)
}

/// The bytes the build's arrays of one value per texel and view may take under `budget`
/// ([`wavetex_capture::ReadParams::max_texel_view_bytes`]): three quarters, the quarter that
/// held images may take left to them. The views in flight (their half) are taken during
/// unwrapping and the residual's re-solve, when the arrays hold about half of their peak, so
/// at those stages the sum may pass the budget by about a tenth at the extreme.
pub fn texel_view_bytes(budget: u64) -> u64 {
    budget / 4 * 3
}

/// Budget when the machine's memory cannot be read.
pub const FALLBACK_BUDGET: u64 = 8 << 30;

/// Parses a byte count: digits with an optional fraction and an optional binary suffix
/// `K`, `M`, `G`, `T` (also `KB`, `KiB` and Kubernetes' `Ki`, any case), e.g. `8G`, `1.5G`, `512M`, `1000000`.
pub fn parse_bytes(s: &str) -> Result<u64, String> {
    let t = s.trim();
    let split = t
        .find(|c: char| !(c.is_ascii_digit() || c == '.'))
        .unwrap_or(t.len());
    let (number, unit) = t.split_at(split);
    let value: f64 = number
        .parse()
        .map_err(|_| format!("{s:?} is not a size (e.g. 8G, 512M, 1000000)"))?;
    let shift = match unit.trim().to_ascii_lowercase().as_str() {
        "" | "b" => 0,
        "k" | "ki" | "kb" | "kib" => 10,
        "m" | "mi" | "mb" | "mib" => 20,
        "g" | "gi" | "gb" | "gib" => 30,
        "t" | "ti" | "tb" | "tib" => 40,
        other => return Err(format!("{s:?}: unknown unit {other:?} (use K, M, G or T)")),
    };
    let bytes = value * (1u64 << shift) as f64;
    if !(bytes.is_finite() && bytes >= 1.0 && bytes < u64::MAX as f64) {
        return Err(format!("{s:?} is not a size from 1 byte to 16 EiB"));
    }
    Ok(bytes as u64)
}

/// Physical memory of this machine (`MemTotal` of `/proc/meminfo`), where it can be read.
pub fn machine_memory() -> Option<u64> {
    let text = std::fs::read_to_string("/proc/meminfo").ok()?;
    let line = text.lines().find(|l| l.starts_with("MemTotal:"))?;
    let kib: u64 = line.split_whitespace().nth(1)?.parse().ok()?;
    kib.checked_mul(1024)
}

/// The memory limit of this process's control group (cgroup v2 `memory.max`, v1
/// `memory.limit_in_bytes` of the `memory` controller's group, as `/proc/self/cgroup` names
/// it), where one is set: what a container, a Kubernetes pod or a Slurm job with `--mem` allows,
/// which the machine's memory does not tell.
pub fn cgroup_limit() -> Option<u64> {
    let text = std::fs::read_to_string("/proc/self/cgroup").ok()?;
    cgroup_limit_from(&text, |path| std::fs::read_to_string(path).ok())
}

/// [`cgroup_limit`] from the text of `/proc/self/cgroup`, reading each limit file with `read`.
fn cgroup_limit_from(cgroups: &str, read: impl Fn(&str) -> Option<String>) -> Option<u64> {
    let mut limits = Vec::new();
    for line in cgroups.lines() {
        let mut parts = line.splitn(3, ':');
        let (Some(_), Some(controllers), Some(path)) = (parts.next(), parts.next(), parts.next())
        else {
            continue;
        };
        let path = path.trim_end_matches('/');
        let file = if controllers.is_empty() {
            format!("/sys/fs/cgroup{path}/memory.max")
        } else if controllers.split(',').any(|c| c == "memory") {
            format!("/sys/fs/cgroup/memory{path}/memory.limit_in_bytes")
        } else {
            continue;
        };
        // "max" (v2) or a value near i64::MAX rounded to pages (v1): no limit.
        if let Some(v) = read(&file).and_then(|t| t.trim().parse::<u64>().ok()) {
            if v > 0 && v < 1 << 60 {
                limits.push(v);
            }
        }
    }
    limits.into_iter().min()
}

/// The default budget: half the machine's memory, else [`FALLBACK_BUDGET`]; within a control
/// group with a memory limit, at most three quarters of that limit (the budget bounds estimates,
/// and a group's limit kills the process when passed).
pub fn default_budget() -> u64 {
    default_budget_for(machine_memory(), cgroup_limit())
}

/// [`default_budget`] for a machine of `machine` bytes in a group limited to `group` bytes.
fn default_budget_for(machine: Option<u64>, group: Option<u64>) -> u64 {
    let half = machine.map_or(FALLBACK_BUDGET, |m| m / 2);
    group.map_or(half, |g| half.min(g / 4 * 3))
}

/// Most bytes of decoded images a build within `budget` holds
/// ([`wavetex_capture::ReadParams::max_held_image_bytes`]).
pub fn held_image_bytes(budget: u64) -> u64 {
    budget / HELD_IMAGES_SHARE
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sizes_parse_with_binary_units() {
        assert_eq!(parse_bytes("1000000"), Ok(1_000_000));
        assert_eq!(parse_bytes("512M"), Ok(512 << 20));
        assert_eq!(parse_bytes("1.5g"), Ok(3 << 29));
        assert_eq!(parse_bytes(" 2 GiB "), Ok(2 << 30));
        assert_eq!(parse_bytes("4kb"), Ok(4096));
        assert_eq!(parse_bytes("64KiB"), Ok(64 << 10));
        assert_eq!(parse_bytes("1073741824"), Ok(1 << 30));
    }

    #[test]
    fn bad_sizes_are_refused_with_the_input_named() {
        for bad in ["", "G", "8Q", "-1G", "0", "1e3", "1e400", "1..5G", "1.2.3G"] {
            let e = parse_bytes(bad).expect_err(bad);
            assert!(e.contains(&format!("{bad:?}")), "{bad}: {e}");
        }
    }

    #[test]
    fn the_default_budget_is_half_the_machine_within_its_group() {
        let b = default_budget();
        let half = machine_memory().map_or(FALLBACK_BUDGET, |m| m / 2);
        match cgroup_limit() {
            Some(g) => assert_eq!(b, half.min(g / 4 * 3)),
            None => assert_eq!(b, half),
        }
        assert!(b > 0);
        let gib = 1u64 << 30;
        assert_eq!(default_budget_for(Some(24 * gib), None), 12 * gib);
        assert_eq!(default_budget_for(Some(24 * gib), Some(4 * gib)), 3 * gib);
        assert_eq!(default_budget_for(Some(24 * gib), Some(64 * gib)), 12 * gib);
        assert_eq!(default_budget_for(None, None), FALLBACK_BUDGET);
    }

    #[test]
    fn cgroup_limits_are_read_from_either_version() {
        let files = |path: &str| -> Option<String> {
            match path {
                "/sys/fs/cgroup/job/memory.max" => Some("4294967296\n".into()),
                "/sys/fs/cgroup/open/memory.max" => Some("max\n".into()),
                "/sys/fs/cgroup/memory/pod/a/memory.limit_in_bytes" => Some("419430400\n".into()),
                "/sys/fs/cgroup/memory/memory.limit_in_bytes" => {
                    Some("9223372036854771712\n".into())
                }
                _ => None,
            }
        };
        assert_eq!(cgroup_limit_from("0::/job\n", files), Some(4 << 30));
        assert_eq!(cgroup_limit_from("0::/open\n", files), None);
        let v1 = "5:devices:/\n4:memory:/pod/a\n1:cpu,cpuacct:/\n";
        assert_eq!(cgroup_limit_from(v1, files), Some(419_430_400));
        assert_eq!(cgroup_limit_from("4:memory:/\n", files), None);
        assert_eq!(cgroup_limit_from("garbage\n", files), None);
    }
}
