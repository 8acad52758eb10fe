//! The fault timeline (DESIGN §9.2): a TOML file of `[[events]]`, each a fault to inject or clear
//! at a simulation time, read by `hannibal run --faults FILE` (which checks it before anything
//! starts) and played by body-sim (`body-sim --faults FILE`), which applies each event on the
//! first frame at or after its time, so a lockstep run plays it the same every time.
//!
//! The optional run settings (`world`, `seed`, `duration_s`) and the `[[expect]]` checks are for
//! campaigns; a run takes its settings from its flags, but an event after `duration_s` is an
//! error. A fault event's target is a channel (sensor faults) or a joint (`motor-off`,
//! `shaft-shear`). Process events (`kill`, `stop`, `cont`, `restart` of a `process`) are the
//! launcher's to play ([`ScheduledSignal`]): it acts once ground truth shows their time has come,
//! so within a poll of the launcher after it (the events it records carry the time they did).

use std::path::Path;

use ipc_types::msg::{FaultAction, FaultRequest, FaultTarget};
use ipc_types::{FaultMode, Leg};
use serde::Deserialize;

/// What is wrong with a fault timeline. Messages name the file and the line.
#[derive(Debug, thiserror::Error)]
pub enum ScheduleError {
    #[error("cannot read fault timeline {path}: {source}")]
    Read { path: String, source: std::io::Error },
    #[error("malformed fault timeline {path}: {message}")]
    Parse { path: String, message: String },
    #[error("fault timeline {path}, line {line}: {message}")]
    Invalid { path: String, line: usize, message: String },
}

/// One timed fault event.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ScheduledFault {
    pub at_s: f64,
    pub request: FaultRequest,
    /// The line of the file the event starts on.
    pub line: usize,
}

/// What a process event of a timeline does to its process.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ProcessAction {
    /// SIGKILL: a local-processor failure, for a leg-proc.
    Kill,
    /// SIGSTOP: the process hangs.
    Stop,
    /// SIGCONT: a stopped process runs on.
    Cont,
    /// Stop the process (if it runs) and start it again: the repair of a local-processor failure.
    Restart,
}

/// One timed process event, played by the launcher.
#[derive(Debug, Clone, PartialEq)]
pub struct ScheduledSignal {
    pub at_s: f64,
    pub action: ProcessAction,
    /// `leg-L1` ... `leg-R3`, `main` or `body`.
    pub process: String,
    /// The line of the file the event starts on.
    pub line: usize,
}

/// A checked fault timeline, each list in time order (events of the same time in file order).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct FaultSchedule {
    /// The fault events, played by body-sim.
    pub events: Vec<ScheduledFault>,
    /// The process events, played by the launcher.
    pub process_events: Vec<ScheduledSignal>,
}

/// The names of a stack's processes (DESIGN §9.1).
pub fn process_names() -> Vec<String> {
    ipc_types::bus::Wake::all().map(|w| w.process_name()).collect()
}

/// Whether `process` may be restarted: every process but body-sim, which is the robot's body
/// and its world (a new one would start a new run at simulation time 0). The error says why.
pub fn restartable(process: &str) -> Result<(), String> {
    if process == "body" {
        return Err(
            "body cannot be restarted: body-sim is the robot's body and its world, and a new one \
                    would be a new run (stop the set and run it again)"
                .into(),
        );
    }
    Ok(())
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawSchedule {
    #[serde(default)]
    world: Option<String>,
    #[serde(default)]
    seed: Option<u64>,
    #[serde(default)]
    duration_s: Option<f64>,
    #[serde(default)]
    events: Vec<toml::Spanned<RawEvent>>,
    /// Campaign checks (not played by a run).
    #[serde(default)]
    expect: Vec<toml::Table>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawEvent {
    at_s: f64,
    action: String,
    leg: Option<String>,
    target: Option<String>,
    mode: Option<String>,
    value: Option<f32>,
    process: Option<String>,
}

impl FaultSchedule {
    pub fn load(path: &Path) -> Result<Self, ScheduleError> {
        let text = std::fs::read_to_string(path).map_err(|source| ScheduleError::Read {
            path: path.display().to_string(),
            source,
        })?;
        Self::parse(&text, &path.display().to_string())
    }

    /// Parses and checks a timeline; `path` names it in errors.
    pub fn parse(text: &str, path: &str) -> Result<Self, ScheduleError> {
        let raw: RawSchedule = toml::from_str(text).map_err(|e| ScheduleError::Parse {
            path: path.to_string(),
            message: e.to_string(),
        })?;
        let _ = (&raw.world, raw.seed, &raw.expect);
        let line_of = |offset: usize| text[..offset.min(text.len())].matches('\n').count() + 1;
        let mut events = Vec::new();
        let mut process_events = Vec::new();
        for spanned in &raw.events {
            let line = line_of(spanned.span().start);
            let invalid = |message: String| ScheduleError::Invalid {
                path: path.to_string(),
                line,
                message,
            };
            let e = spanned.get_ref();
            if !(e.at_s.is_finite() && e.at_s >= 0.0) {
                return Err(invalid(format!("at_s must be a time of 0 s or later, not {}", e.at_s)));
            }
            if let Some(d) = raw.duration_s
                && e.at_s > d
            {
                return Err(invalid(format!("at_s {} is after duration_s {d}", e.at_s)));
            }
            if let Some(action) = process_action(e).map_err(invalid)? {
                process_events.push(ScheduledSignal {
                    at_s: e.at_s,
                    action,
                    process: e.process.clone().unwrap_or_default(),
                    line,
                });
                continue;
            }
            let request = event_request(e).map_err(invalid)?;
            events.push(ScheduledFault {
                at_s: e.at_s,
                request,
                line,
            });
        }
        events.sort_by(|a, b| a.at_s.total_cmp(&b.at_s));
        process_events.sort_by(|a, b| a.at_s.total_cmp(&b.at_s));
        Ok(FaultSchedule { events, process_events })
    }

    /// The time and line of the last event of either kind, if there is one.
    pub fn last(&self) -> Option<(f64, usize)> {
        let faults = self.events.last().map(|e| (e.at_s, e.line));
        let signals = self.process_events.last().map(|e| (e.at_s, e.line));
        faults.into_iter().chain(signals).max_by(|a, b| a.0.total_cmp(&b.0))
    }
}

/// The action of a process event (`None` for a fault event), checked: a process that exists,
/// and no fault fields.
fn process_action(e: &RawEvent) -> Result<Option<ProcessAction>, String> {
    let action = match e.action.as_str() {
        "kill" => ProcessAction::Kill,
        "stop" => ProcessAction::Stop,
        "cont" => ProcessAction::Cont,
        "restart" => ProcessAction::Restart,
        _ => return Ok(None),
    };
    let given = [
        ("leg", e.leg.is_some()),
        ("target", e.target.is_some()),
        ("mode", e.mode.is_some()),
        ("value", e.value.is_some()),
    ];
    if let Some((name, _)) = given.iter().find(|(_, g)| *g) {
        return Err(format!("action `{}` takes no `{name}`", e.action));
    }
    let names = process_names();
    match &e.process {
        None => Err(format!("action `{}` needs `process`", e.action)),
        Some(p) if !names.contains(p) => Err(format!("unknown process `{p}` (expected one of: {})", names.join(" "))),
        Some(p) if action == ProcessAction::Restart => restartable(p).map(|()| Some(action)),
        Some(_) => Ok(Some(action)),
    }
}

fn event_request(e: &RawEvent) -> Result<FaultRequest, String> {
    let field = |name: &str, value: &Option<String>| {
        value
            .clone()
            .ok_or_else(|| format!("action `{}` needs `{name}`", e.action))
    };
    let action = match e.action.as_str() {
        "fault" => {
            let mode: FaultMode = field("mode", &e.mode)?.parse().map_err(|x| format!("{x}"))?;
            FaultAction::Inject { mode, value: e.value }
        }
        "clear" => {
            for (name, given) in [("mode", e.mode.is_some()), ("value", e.value.is_some())] {
                if given {
                    return Err(format!("action `clear` takes no `{name}`"));
                }
            }
            FaultAction::Clear
        }
        a => {
            return Err(format!(
                "unknown action `{a}` (expected one of: fault clear kill stop cont restart)"
            ));
        }
    };
    if e.process.is_some() {
        return Err(format!("action `{}` takes no `process`", e.action));
    }
    let leg: Leg = field("leg", &e.leg)?.parse().map_err(|x| format!("{x}"))?;
    let target: FaultTarget = field("target", &e.target)?.parse().map_err(|x| format!("{x}"))?;
    FaultRequest::new(leg, target, action).map_err(|x| x.to_string())
}

#[cfg(test)]
mod tests {
    use super::*;
    use ipc_types::Channel;

    #[test]
    fn a_timeline_is_read_in_time_order() {
        let text = r#"
duration_s = 60.0

[[events]]
at_s = 30.0
action = "clear"
leg = "L1"
target = "shoulder-force"

[[events]]
at_s = 10.0
action = "fault"
leg = "L1"
target = "shoulder-force"
mode = "offset"
value = -20.0

[[expect]]
kind = "sensor-broken"
"#;
        let s = FaultSchedule::parse(text, "t.toml").unwrap();
        assert_eq!(s.events.len(), 2);
        assert_eq!(s.events[0].at_s, 10.0);
        assert_eq!(
            s.events[0].request.action,
            FaultAction::Inject {
                mode: FaultMode::Offset,
                value: Some(-20.0)
            }
        );
        assert_eq!(s.events[1].request.target, FaultTarget::Channel(Channel::ShoulderForce));
        assert_eq!(s.events[1].request.action, FaultAction::Clear);
        assert_eq!(s.last(), Some((30.0, 4)));
    }

    #[test]
    fn process_events_are_the_launchers_and_count_for_the_end() {
        let text = "[[events]]\nat_s = 5.0\naction = \"cont\"\nprocess = \"leg-R2\"\n\n\
                    [[events]]\nat_s = 2.0\naction = \"stop\"\nprocess = \"leg-R2\"\n\n\
                    [[events]]\nat_s = 3.0\naction = \"clear\"\nleg = \"L1\"\ntarget = \"ankle\"\n";
        let s = FaultSchedule::parse(text, "t.toml").unwrap();
        assert_eq!(s.events.len(), 1);
        let signals: Vec<(f64, ProcessAction, &str)> = s
            .process_events
            .iter()
            .map(|e| (e.at_s, e.action, e.process.as_str()))
            .collect();
        assert_eq!(
            signals,
            [
                (2.0, ProcessAction::Stop, "leg-R2"),
                (5.0, ProcessAction::Cont, "leg-R2")
            ]
        );
        assert_eq!(s.last(), Some((5.0, 1)));
        assert!(process_names().contains(&"body".to_string()));
    }

    fn error(text: &str) -> String {
        FaultSchedule::parse(text, "t.toml").unwrap_err().to_string()
    }

    #[test]
    fn a_bad_event_is_named_with_its_line() {
        let head = "[[events]]\nat_s = 1.0\n";
        for (body, needle) in [
            (
                "action = \"fault\"\nleg = \"L9\"\ntarget = \"ankle\"\nmode = \"stuck\"\n",
                "unknown leg `L9`",
            ),
            (
                "action = \"fault\"\nleg = \"L1\"\ntarget = \"elbow\"\nmode = \"stuck\"\n",
                "`elbow`",
            ),
            (
                "action = \"fault\"\nleg = \"L1\"\ntarget = \"ankle\"\nmode = \"melt\"\n",
                "unknown fault mode `melt`",
            ),
            (
                "action = \"fault\"\nleg = \"L1\"\ntarget = \"ankle\"\nmode = \"noise\"\nvalue = 2.0\n",
                "outside 0..=1",
            ),
            (
                "action = \"fault\"\nleg = \"L1\"\ntarget = \"ankle\"\nmode = \"offset\"\n",
                "offset needs a value",
            ),
            ("action = \"fault\"\nleg = \"L1\"\ntarget = \"ankle\"\n", "needs `mode`"),
            (
                "action = \"explode\"\nleg = \"L1\"\ntarget = \"ankle\"\n",
                "unknown action `explode`",
            ),
            ("action = \"kill\"\nprocess = \"leg-L7\"\n", "unknown process `leg-L7`"),
            ("action = \"restart\"\nprocess = \"body\"\n", "body cannot be restarted"),
            ("action = \"stop\"\n", "needs `process`"),
            (
                "action = \"cont\"\nprocess = \"main\"\nleg = \"L1\"\n",
                "takes no `leg`",
            ),
            (
                "action = \"fault\"\nleg = \"L1\"\ntarget = \"knee\"\nmode = \"noise\"\nvalue = 0.1\n",
                "not on the joint knee",
            ),
            (
                "action = \"fault\"\nleg = \"L1\"\ntarget = \"hip-pos\"\nmode = \"shaft-shear\"\n",
                "acts on a joint",
            ),
        ] {
            let text = format!("# a timeline\n{head}{body}");
            let e = error(&text);
            assert!(e.contains(needle) && e.contains("line 2"), "`{needle}` not in: {e}");
        }
        assert!(error("[[events]]\nat_s = 1.0\naction = \"fault\"\ncolour = 3\n").contains("colour"));
        assert!(error("[[events]]\naction = \"clear\"\n").contains("at_s"));
        assert!(
            error("duration_s = 5.0\n[[events]]\nat_s = 9.0\naction = \"clear\"\nleg = \"L1\"\ntarget = \"ankle\"\n")
                .contains("after duration_s")
        );
        assert!(
            error("[[events]]\nat_s = -1.0\naction = \"clear\"\nleg = \"L1\"\ntarget = \"ankle\"\n").contains("at_s")
        );
    }
}
