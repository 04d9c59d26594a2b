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

/// Parses a byte count with an optional unit: `4GiB`, `500 MiB`, `1.5G`, `2048` (bytes).
pub fn parse_bytes(s: &str) -> Result<u64, String> {
    let lower = s.trim().to_ascii_lowercase();
    let (number, unit) = lower.split_at(
        lower
            .find(|c: char| c.is_ascii_alphabetic())
            .unwrap_or(lower.len()),
    );
    let scale: u64 = match unit.trim() {
        "" | "b" => 1,
        "k" | "kb" | "kib" => 1 << 10,
        "m" | "mb" | "mib" => 1 << 20,
        "g" | "gb" | "gib" => 1 << 30,
        "t" | "tb" | "tib" => 1 << 40,
        u => return Err(format!("unknown unit '{u}' (use B, KiB, MiB, GiB)")),
    };
    let n: f64 = number
        .trim()
        .parse()
        .map_err(|_| format!("'{s}' is not a size"))?;
    let bytes = n * scale as f64;
    if !(bytes.is_finite() && bytes >= 1.0 && bytes < u64::MAX as f64) {
        return Err(format!("'{s}': a memory limit must be a positive size"));
    }
    Ok(bytes as u64)
}

/// Reads an optional byte count given as a number of bytes or as text for [`parse_bytes`].
pub fn deserialize_bytes<'de, D: serde::Deserializer<'de>>(d: D) -> Result<Option<u64>, D::Error> {
    #[derive(serde::Deserialize)]
    #[serde(untagged)]
    enum Bytes {
        Count(u64),
        Text(String),
    }
    match <Option<Bytes> as serde::Deserialize>::deserialize(d)? {
        None => Ok(None),
        Some(Bytes::Count(0)) => Err(serde::de::Error::custom("a memory limit must be positive")),
        Some(Bytes::Count(n)) => Ok(Some(n)),
        Some(Bytes::Text(t)) => parse_bytes(&t).map(Some).map_err(serde::de::Error::custom),
    }
}

/// A job that would not fit in memory.
#[derive(Debug, thiserror::Error)]
#[error("{what} for {elements} elements needs {need}, above the memory limit of {limit}; {advice}", need = human(*needed), limit = human(*limit))]
pub struct MemoryError {
    /// What would be allocated.
    pub what: String,
    /// Elements asked for.
    pub elements: usize,
    /// Bytes needed.
    pub needed: u64,
    /// The limit, bytes.
    pub limit: u64,
    /// What would fit instead, as the flags to give.
    pub advice: String,
}
