//! Where and how the stack's processes are scheduled: a CPU placement per process
//! (`sched_setaffinity(2)`) and an optional real-time priority (`SCHED_FIFO`), applied by the
//! launcher to each process it starts (`hannibal run --cpus MAP --realtime PRIO`).
//!
//! A map is a comma-separated list of `PROCESS=CPUS`: the process is `body`, `main`, `legs` (every
//! leg-proc), one leg-proc (`L1` or `leg-L1`) or `all`; the CPUs are one CPU (`1`), a range
//! (`0-1`) or several joined by `+` (`0+1`). A later entry overrides an earlier one for the
//! processes it names, so `all=1,body=0` puts body-sim on CPU 0 and everything else on CPU 1.

use std::fmt;

use ipc_types::Leg;

/// The CPUs of this machine the launcher may use.
pub fn available_cpus() -> usize {
    std::thread::available_parallelism().map_or(1, |n| n.get())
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
    fn matches(&self, process: &str) -> bool {
        match self {
            Target::All => true,
            Target::Legs => process.starts_with("leg-"),
            Target::Process(p) => p == process,
        }
    }
}

/// A CPU placement and real-time priority for the set.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct Placement {
    rules: Vec<(Target, Vec<usize>)>,
    /// `SCHED_FIFO` priority (1 to 99) of every process, if any.
    pub realtime: Option<i32>,
    /// The map as given, or the name it was given (for reports).
    spec: String,
}

impl fmt::Display for Placement {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let spec = if self.spec.is_empty() { "any CPU" } else { &self.spec };
        match self.realtime {
            Some(p) => write!(f, "{spec}, SCHED_FIFO {p}"),
            None => f.write_str(spec),
        }
    }
}

impl Placement {
    /// Parses a map (empty: no placement) for a machine with `cpus` CPUs, and a real-time
    /// priority. An error names the entry that is wrong.
    pub fn parse(spec: &str, realtime: Option<i32>, cpus: usize) -> Result<Self, String> {
        if let Some(p) = realtime
            && !(1..=99).contains(&p)
        {
            return Err(format!("--realtime takes a SCHED_FIFO priority from 1 to 99, not {p}"));
        }
        let mut rules = Vec::new();
        for entry in spec.split(',').map(str::trim).filter(|e| !e.is_empty()) {
            let (who, which) = entry
                .split_once('=')
                .ok_or_else(|| format!("CPU map entry `{entry}` is not PROCESS=CPUS"))?;
            let target = match who.trim() {
                "all" => Target::All,
                "legs" => Target::Legs,
                "body" | "main" => Target::Process(who.trim().to_string()),
                other => {
                    let leg = other.strip_prefix("leg-").unwrap_or(other);
                    let leg: Leg = leg.parse().map_err(|_| {
                        format!(
                            "CPU map entry `{entry}`: no process `{other}` (body, main, legs, all, or a leg L1..R3)"
                        )
                    })?;
                    Target::Process(format!("leg-{leg}"))
                }
            };
            rules.push((
                target,
                parse_cpus(which.trim(), cpus).map_err(|e| format!("CPU map entry `{entry}`: {e}"))?,
            ));
        }
        Ok(Placement {
            rules,
            realtime,
            spec: spec.trim().to_string(),
        })
    }

    /// The same placement, reported as `name` instead of its map.
    pub fn named(mut self, name: &str) -> Self {
        self.spec = name.to_string();
        self
    }

    /// The CPUs `process` is placed on, if the map names it.
    pub fn cpus_of(&self, process: &str) -> Option<&[usize]> {
        self.rules
            .iter()
            .rev()
            .find(|(t, _)| t.matches(process))
            .map(|(_, c)| c.as_slice())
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
        if let Some(priority) = self.realtime {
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

fn parse_cpus(text: &str, cpus: usize) -> Result<Vec<usize>, String> {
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
        if hi >= cpus {
            return Err(format!(
                "CPU {hi} does not exist (this machine has CPUs 0 to {})",
                cpus - 1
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
        let p = Placement::parse("all=1, body=0, legs=0-1, leg-R3=1, L1=0+1", None, 2).unwrap();
        assert_eq!(p.cpus_of("body"), Some(&[0][..]));
        assert_eq!(p.cpus_of("main"), Some(&[1][..]));
        assert_eq!(p.cpus_of("leg-L2"), Some(&[0, 1][..]));
        assert_eq!(p.cpus_of("leg-R3"), Some(&[1][..]));
        assert_eq!(p.cpus_of("leg-L1"), Some(&[0, 1][..]));
        assert_eq!(Placement::parse("", None, 2).unwrap().cpus_of("body"), None);
        assert_eq!(p.to_string(), "all=1, body=0, legs=0-1, leg-R3=1, L1=0+1");
        let named = Placement::parse("body=0", Some(5), 2).unwrap().named("split");
        assert_eq!(named.to_string(), "split, SCHED_FIFO 5");
        assert_eq!(named.cpus_of("body"), Some(&[0][..]));
    }

    #[test]
    fn a_bad_map_or_priority_names_what_is_wrong() {
        for (spec, rt, what) in [
            ("body", None, "`body` is not PROCESS=CPUS"),
            ("leg-L4=0", None, "no process `leg-L4`"),
            ("tail=0", None, "no process `tail`"),
            ("body=2", None, "CPU 2 does not exist (this machine has CPUs 0 to 1)"),
            ("body=x", None, "`x` is not a CPU number"),
            ("body=1-0", None, "the CPU range `1-0` is empty"),
            ("", Some(0), "priority from 1 to 99, not 0"),
            ("", Some(100), "not 100"),
        ] {
            let e = Placement::parse(spec, rt, 2).unwrap_err();
            assert!(e.contains(what), "{spec}: {e}");
        }
    }

    #[test]
    fn a_placed_process_runs_on_its_cpu() {
        // This process's own thread, placed on CPU 0 (every machine has it) and back.
        let me = 0;
        let p = Placement::parse("all=0", None, available_cpus()).unwrap();
        assert!(p.apply("body", me).is_empty());
        // SAFETY: sched_getcpu has no preconditions.
        assert_eq!(unsafe { libc::sched_getcpu() }, 0);
        let anywhere = format!("all=0-{}", available_cpus() - 1);
        assert!(
            Placement::parse(&anywhere, None, available_cpus())
                .unwrap()
                .apply("body", me)
                .is_empty()
        );
    }
}
