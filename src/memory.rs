//! Memory accounting: what a job will need before it allocates, what the machine has, and
//! the peak the process reached.

/// Bytes of memory available to new allocations (`MemAvailable` of /proc/meminfo), if known.
pub fn available_bytes() -> Option<u64> {
    let text = std::fs::read_to_string("/proc/meminfo").ok()?;
    kib_field(&text, "MemAvailable:")
}

/// Peak resident memory of this process so far (`VmHWM`), if known.
pub fn peak_bytes() -> Option<u64> {
    let text = std::fs::read_to_string("/proc/self/status").ok()?;
    kib_field(&text, "VmHWM:")
}

fn kib_field(text: &str, key: &str) -> Option<u64> {
    let line = text.lines().find(|l| l.starts_with(key))?;
    let kib: u64 = line[key.len()..].split_whitespace().next()?.parse().ok()?;
    Some(kib * 1024)
}

/// Default limit: 80 % of available memory, or 4 GiB when that cannot be read.
pub fn default_limit() -> u64 {
    available_bytes().map_or(4 << 30, |a| a / 10 * 8)
}

/// Formats a byte count for people (GiB / MiB / KiB).
pub fn human(bytes: u64) -> String {
    let b = bytes as f64;
    if b >= (1u64 << 30) as f64 {
        format!("{:.2} GiB", b / (1u64 << 30) as f64)
    } else if b >= (1u64 << 20) as f64 {
        format!("{:.1} MiB", b / (1u64 << 20) as f64)
    } else {
        format!("{:.0} KiB", b / 1024.0)
    }
}

/// A job that would not fit in memory.
#[derive(Debug, thiserror::Error)]
#[error("{what} for {elements} elements needs {need}, above the memory limit of {limit}; at most {fit} elements fit: use --elements {fit} (or a larger --element-size, or raise --memory-limit)", need = human(*needed), limit = human(*limit))]
pub struct MemoryError {
    /// What would be allocated.
    pub what: String,
    /// Elements asked for.
    pub elements: usize,
    /// Bytes needed.
    pub needed: u64,
    /// The limit, bytes.
    pub limit: u64,
    /// Most elements that fit under the limit.
    pub fit: usize,
}
