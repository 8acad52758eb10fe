//! Where and how the stack's processes are scheduled: a CPU placement per process
//! (`sched_setaffinity(2)`) and an optional real-time priority per process (`SCHED_FIFO`), applied
//! by the launcher to each process it starts (`hannibal run --cpus MAP --realtime MAP`).
//!
//! A map is a comma-separated list of `PROCESS=VALUE`: the process is `body`, `main`, `legs` (every
//! leg-proc), one leg-proc (`L1` or `leg-L1`) or `all`. For `--cpus` the value is one CPU (`1`), a
//! range (`0-1`) or several joined by `+` (`0+1`); for `--realtime` a `SCHED_FIFO` priority from 1
//! to 99, and a bare priority (`--realtime 10`) is `all=10`. A later entry overrides an earlier one
//! for the processes it names, so `all=1,body=0` puts body-sim on CPU 0 and everything else on
//! CPU 1.

use std::fmt;

use ipc_types::Leg;

/// The CPUs the launcher may run on (its own affinity), in order.
pub fn allowed_cpus() -> Vec<usize> {
    // SAFETY: a zeroed cpu_set_t is a valid empty set; sched_getaffinity fills at most its size,
    // and CPU_ISSET reads within it.
    unsafe {
        let mut set: libc::cpu_set_t = std::mem::zeroed();
        if libc::sched_getaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &mut set) != 0 {
            return vec![0];
        }
        (0..libc::CPU_SETSIZE as usize)
            .filter(|&c| libc::CPU_ISSET(c, &set))
            .collect()
    }
}

/// Which processes an entry of a map names.
#[derive(Debug, Clone, PartialEq, Eq)]
enum Target {
    All,
    Legs,
    /// One process by its name in the set (`body`, `main`, `leg-L1`, ...).
    Process(String),
}

impl Target {
    fn parse(who: &str, entry: &str) -> Result<Self, String> {
        Ok(match who {
            "all" => Target::All,
            "legs" => Target::Legs,
            "body" | "main" => Target::Process(who.to_string()),
            other => {
                let leg = other.strip_prefix("leg-").unwrap_or(other);
                let leg: Leg = leg.parse().map_err(|_| {
                    format!("entry `{entry}`: no process `{other}` (body, main, legs, all, or a leg L1..R3)")
                })?;
                Target::Process(format!("leg-{leg}"))
            }
        })
    }

    fn matches(&self, process: &str) -> bool {
        match self {
            Target::All => true,
            Target::Legs => process.starts_with("leg-"),
            Target::Process(p) => p == process,
        }
    }
}

/// A map of `PROCESS=VALUE` entries; the last entry that names a process holds for it.
#[derive(Debug, Clone, PartialEq, Eq)]
struct Map<V> {
    entries: Vec<(Target, V)>,
}

impl<V> Default for Map<V> {
    fn default() -> Self {
        Map { entries: Vec::new() }
    }
}

impl<V> Map<V> {
    /// Parses `spec`; a bare value (no `=`) is `all=VALUE` if `bare` allows it.
    fn parse(spec: &str, what: &str, bare: bool, value: impl Fn(&str) -> Result<V, String>) -> Result<Self, String> {
        let mut entries = Vec::new();
        for entry in spec.split(',').map(str::trim).filter(|e| !e.is_empty()) {
            let (who, which) = match entry.split_once('=') {
                Some((w, v)) => (w.trim(), v.trim()),
                None if bare => ("all", entry),
                None => return Err(format!("{what} entry `{entry}` is not PROCESS=VALUE")),
            };
            let target = Target::parse(who, entry).map_err(|e| format!("{what} {e}"))?;
            let v = value(which).map_err(|e| format!("{what} entry `{entry}`: {e}"))?;
            entries.push((target, v));
        }
        Ok(Map { entries })
    }

    fn of(&self, process: &str) -> Option<&V> {
        self.entries
            .iter()
            .rev()
            .find(|(t, _)| t.matches(process))
            .map(|(_, v)| v)
    }
}

/// A CPU placement and real-time priorities for the set.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct Placement {
    cpus: Map<Vec<usize>>,
    realtime: Map<i32>,
    /// The maps as given, or the name they were given (for reports).
    spec: String,
}

impl fmt::Display for Placement {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(if self.spec.is_empty() { "any CPU" } else { &self.spec })
    }
}

impl Placement {
    /// Parses a CPU map (on the CPUs `allowed`) and a priority map (either empty: none). An error
    /// names the entry that is wrong.
    pub fn parse(cpu_map: &str, realtime_map: &str, allowed: &[usize]) -> Result<Self, String> {
        let cpu_map = cpu_map.trim();
        let realtime_map = realtime_map.trim();
        let spec = match (cpu_map.is_empty(), realtime_map.is_empty()) {
            (_, true) => cpu_map.to_string(),
            (true, false) => format!("SCHED_FIFO {realtime_map}"),
            (false, false) => format!("{cpu_map}, SCHED_FIFO {realtime_map}"),
        };
        Ok(Placement {
            cpus: Map::parse(cpu_map, "CPU map", false, |v| parse_cpus(v, allowed))?,
            realtime: Map::parse(realtime_map, "--realtime", true, parse_priority)?,
            spec,
        })
    }

    /// The same placement, reported as `name` instead of its maps.
    pub fn named(mut self, name: &str) -> Self {
        self.spec = name.to_string();
        self
    }

    /// True if any process gets a real-time priority.
    pub fn realtime(&self) -> bool {
        !self.realtime.entries.is_empty()
    }

    /// The CPUs `process` is placed on, if the map names it.
    pub fn cpus_of(&self, process: &str) -> Option<&[usize]> {
        self.cpus.of(process).map(Vec::as_slice)
    }

    /// The `SCHED_FIFO` priority of `process`, if the map names it.
    pub fn priority_of(&self, process: &str) -> Option<i32> {
        self.realtime.of(process).copied()
    }

    /// Places process `name` (pid `pid`) and gives it its priority. What the system refuses is
    /// returned as a warning to show (the process runs on, unplaced or at normal priority).
    pub fn apply(&self, name: &str, pid: i32) -> Vec<String> {
        let mut warnings = Vec::new();
        if let Some(cpus) = self.cpus_of(name) {
            // SAFETY: a zeroed cpu_set_t is a valid empty set; CPU_SET writes within it (the CPU
            // numbers were checked against the machine's count, far below CPU_SETSIZE).
            let result = unsafe {
                let mut set: libc::cpu_set_t = std::mem::zeroed();
                for &c in cpus {
                    libc::CPU_SET(c, &mut set);
                }
                libc::sched_setaffinity(pid, std::mem::size_of::<libc::cpu_set_t>(), &set)
            };
            if result != 0 {
                let e = std::io::Error::last_os_error();
                warnings.push(format!("cannot place {name} on CPU {cpus:?}: {e}; it runs on any CPU"));
            }
        }
        if let Some(priority) = self.priority_of(name) {
            let param = libc::sched_param {
                sched_priority: priority,
            };
            // SAFETY: sched_setscheduler(2) on a child's pid with a valid parameter.
            if unsafe { libc::sched_setscheduler(pid, libc::SCHED_FIFO, &param) } != 0 {
                let e = std::io::Error::last_os_error();
                warnings.push(format!(
                    "cannot give {name} real-time priority SCHED_FIFO {priority}: {e} (it needs CAP_SYS_NICE or \
                     an rtprio limit); it runs at normal priority"
                ));
            }
        }
        warnings
    }
}

fn parse_priority(text: &str) -> Result<i32, String> {
    match text.parse::<i32>() {
        Ok(p) if (1..=99).contains(&p) => Ok(p),
        _ => Err(format!("a SCHED_FIFO priority is from 1 to 99, not `{text}`")),
    }
}

fn parse_cpus(text: &str, allowed: &[usize]) -> Result<Vec<usize>, String> {
    let mut out = Vec::new();
    for part in text.split('+') {
        let (lo, hi) = match part.split_once('-') {
            Some((a, b)) => (a, b),
            None => (part, part),
        };
        let number = |s: &str| {
            s.trim()
                .parse::<usize>()
                .map_err(|_| format!("`{s}` is not a CPU number"))
        };
        let (lo, hi) = (number(lo)?, number(hi)?);
        if lo > hi {
            return Err(format!("the CPU range `{part}` is empty"));
        }
        if let Some(c) = (lo..=hi).find(|c| !allowed.contains(c)) {
            return Err(format!(
                "CPU {c} is not one the stack may run on (it may use CPUs {allowed:?})"
            ));
        }
        out.extend(lo..=hi);
    }
    out.sort_unstable();
    out.dedup();
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn later_entries_override_earlier_ones_for_the_processes_they_name() {
        let p = Placement::parse("all=1, body=0, legs=0-1, leg-R3=1, L1=0+1", "", &[0, 1]).unwrap();
        assert_eq!(p.cpus_of("body"), Some(&[0][..]));
        assert_eq!(p.cpus_of("main"), Some(&[1][..]));
        assert_eq!(p.cpus_of("leg-L2"), Some(&[0, 1][..]));
        assert_eq!(p.cpus_of("leg-R3"), Some(&[1][..]));
        assert_eq!(p.cpus_of("leg-L1"), Some(&[0, 1][..]));
        assert_eq!(p.priority_of("body"), None);
        assert!(!p.realtime());
        assert_eq!(p.to_string(), "all=1, body=0, legs=0-1, leg-R3=1, L1=0+1");
        assert_eq!(Placement::parse("", "", &[0, 1]).unwrap().cpus_of("body"), None);
        assert_eq!(Placement::parse("", "", &[0, 1]).unwrap().to_string(), "any CPU");

        let graded = Placement::parse("", "body=10,main=15,legs=20,R3=30", &[0, 1]).unwrap();
        assert_eq!(graded.priority_of("body"), Some(10));
        assert_eq!(graded.priority_of("main"), Some(15));
        assert_eq!(graded.priority_of("leg-L1"), Some(20));
        assert_eq!(graded.priority_of("leg-R3"), Some(30));
        assert!(graded.realtime());
        let all = Placement::parse("body=0", "12", &[0, 1]).unwrap();
        assert_eq!(
            all.priority_of("leg-L2"),
            Some(12),
            "a bare priority is every process's"
        );
        assert_eq!(all.to_string(), "body=0, SCHED_FIFO 12");
        assert_eq!(all.named("split").to_string(), "split");
    }

    #[test]
    fn a_bad_map_or_priority_names_what_is_wrong() {
        for (cpus, rt, what) in [
            ("body", "", "CPU map entry `body` is not PROCESS=VALUE"),
            ("leg-L4=0", "", "no process `leg-L4`"),
            ("tail=0", "", "no process `tail`"),
            (
                "body=2",
                "",
                "CPU 2 is not one the stack may run on (it may use CPUs [0, 1])",
            ),
            ("body=0-2", "", "CPU 2 is not one"),
            ("body=x", "", "`x` is not a CPU number"),
            ("body=1-0", "", "the CPU range `1-0` is empty"),
            ("", "0", "priority is from 1 to 99, not `0`"),
            ("", "legs=100", "--realtime entry `legs=100`"),
            ("", "arm=5", "--realtime entry `arm=5`: no process `arm`"),
        ] {
            let e = Placement::parse(cpus, rt, &[0, 1]).unwrap_err();
            assert!(e.contains(what), "{cpus} / {rt}: {e}");
        }
    }

    #[test]
    fn a_placed_process_runs_on_its_cpu() {
        // This process's own thread (pid 0), placed on the first CPU it may use and back.
        let allowed = allowed_cpus();
        let first = allowed[0];
        let p = Placement::parse(&format!("all={first}"), "", &allowed).unwrap();
        assert!(p.apply("body", 0).is_empty());
        // SAFETY: sched_getcpu has no preconditions.
        assert_eq!(unsafe { libc::sched_getcpu() }, first as i32);
        let anywhere: Vec<String> = allowed.iter().map(usize::to_string).collect();
        let back = Placement::parse(&format!("all={}", anywhere.join("+")), "", &allowed).unwrap();
        assert!(back.apply("body", 0).is_empty());
    }
}
