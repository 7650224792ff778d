//! Sizes that options and file fields decide (a frame rate, a duration, a frame count), checked
//! before anything is allocated: a request that cannot fit is refused with the size it needs,
//! instead of the allocator aborting the process.

use crate::error::{Error, Result};

/// The machine's physical memory in bytes (`u64::MAX` where it cannot be asked).
pub fn memory() -> u64 {
    #[cfg(unix)]
    {
        // SAFETY: sysconf only reads system configuration.
        let (pages, size) = unsafe { (libc::sysconf(libc::_SC_PHYS_PAGES), libc::sysconf(libc::_SC_PAGESIZE)) };
        if pages > 0 && size > 0 {
            return (pages as u64).saturating_mul(size as u64);
        }
    }
    u64::MAX
}

/// Bytes as people read them: `5.4 TB`, `312 MB`.
pub fn human(bytes: f64) -> String {
    let units = ["bytes", "kB", "MB", "GB", "TB", "PB", "EB"];
    let mut v = bytes;
    let mut u = 0;
    while v >= 1000.0 && u + 1 < units.len() {
        v /= 1000.0;
        u += 1;
    }
    if u == 0 {
        format!("{v:.0} {}", units[0])
    } else if v.is_finite() {
        format!("{v:.1} {}", units[u])
    } else {
        "more than any machine has".into()
    }
}

/// `count` items (`noun`) of `item_bytes` each, counted in floating point so that nothing
/// overflows on the way, as a `usize` when they fit in memory; otherwise an error saying what
/// `what` would need, and `hint` (what to change).
pub fn fit(count: f64, item_bytes: f64, noun: &str, what: impl FnOnce() -> String, hint: &str) -> Result<usize> {
    let bytes = count * item_bytes;
    let mem = memory();
    if count.is_finite() && count >= 0.0 && bytes <= mem as f64 && count <= usize::MAX as f64 {
        return Ok(count as usize);
    }
    let have = if mem == u64::MAX { String::new() } else { format!("; this machine has {}", human(mem as f64)) };
    let count = if count.is_finite() { format!("{count:.0}") } else { "unboundedly many".into() };
    Err(Error::Invalid(format!("{}: {count} {noun} would need {}{have}{hint}", what(), human(bytes))))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sizes_read_as_people_read_them() {
        assert_eq!(human(512.0), "512 bytes");
        assert_eq!(human(5.4e12), "5.4 TB");
        assert_eq!(human(f64::INFINITY), "more than any machine has");
    }

    #[test]
    fn what_cannot_fit_is_refused_with_its_size() {
        assert_eq!(fit(1000.0, 8.0, "frames", || "take".into(), "").unwrap(), 1000);
        let e = fit(4e10, 134_976.0, "frames", || "the texture".into(), " (lower --rate)").unwrap_err().to_string();
        assert!(e.starts_with("the texture: 40000000000 frames would need 5.4 PB"), "{e}");
        assert!(e.ends_with("(lower --rate)"), "{e}");
        assert!(fit(f64::NAN, 1.0, "frames", || "x".into(), "").is_err());
        assert!(fit(f64::INFINITY, 1.0, "frames", || "x".into(), "").is_err());
    }
}
