//! What /proc says about a process: its scheduler state, CPU time and peak memory.

/// Clock ticks per second of /proc's CPU times.
fn ticks_per_second() -> f64 {
    // SAFETY: sysconf has no preconditions.
    let t = unsafe { libc::sysconf(libc::_SC_CLK_TCK) };
    if t > 0 { t as f64 } else { 100.0 }
}

fn stat_fields(pid: i32) -> Option<Vec<String>> {
    let text = std::fs::read_to_string(format!("/proc/{pid}/stat")).ok()?;
    // The command name (field 2) is in parentheses and may hold spaces.
    let after = &text[text.rfind(')')? + 2..];
    Some(after.split_whitespace().map(str::to_string).collect())
}

/// The process's state as `ps` shows it: running, sleeping, stopped, zombie, or gone.
pub fn state(pid: i32) -> &'static str {
    match stat_fields(pid).and_then(|f| f.first().cloned()).as_deref() {
        Some("R") => "running",
        Some("S") | Some("D") | Some("I") => "sleeping",
        Some("T") | Some("t") => "stopped",
        Some("Z") => "zombie",
        Some(_) => "other",
        None => "gone",
    }
}

/// User plus system CPU time used so far (s).
pub fn cpu_seconds(pid: i32) -> Option<f64> {
    let f = stat_fields(pid)?;
    // After the command name: state is field 0, utime field 11, stime field 12.
    let utime: f64 = f.get(11)?.parse().ok()?;
    let stime: f64 = f.get(12)?.parse().ok()?;
    Some((utime + stime) / ticks_per_second())
}

/// Peak resident set size (MB), from VmHWM.
pub fn peak_rss_mb(pid: i32) -> Option<f64> {
    let text = std::fs::read_to_string(format!("/proc/{pid}/status")).ok()?;
    let line = text.lines().find(|l| l.starts_with("VmHWM:"))?;
    let kb: f64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kb / 1024.0)
}

/// Voluntary context switches so far: how often the process blocked and was woken again.
pub fn voluntary_switches(pid: i32) -> Option<u64> {
    let text = std::fs::read_to_string(format!("/proc/{pid}/status")).ok()?;
    let line = text.lines().find(|l| l.starts_with("voluntary_ctxt_switches:"))?;
    line.split_whitespace().nth(1)?.parse().ok()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn this_process_is_running_uses_cpu_and_memory() {
        let me = std::process::id() as i32;
        assert!(matches!(state(me), "running" | "sleeping"), "{}", state(me));
        assert!(cpu_seconds(me).is_some());
        assert!(peak_rss_mb(me).unwrap() > 0.1);
        // Counted per thread: the test's own (/proc/<tid> is there for every thread), not the
        // process's main thread, which the test harness leaves waiting.
        // SAFETY: gettid has no preconditions.
        let thread = unsafe { libc::gettid() };
        let before = voluntary_switches(thread).unwrap();
        std::thread::sleep(std::time::Duration::from_millis(2));
        assert!(voluntary_switches(thread).unwrap() > before, "a sleep blocks");
        assert_eq!(state(i32::MAX), "gone");
    }
}
