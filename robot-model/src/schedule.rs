//! The fault timeline (DESIGN §9.2): a TOML file of `[[events]]`, each a fault to inject or clear
//! at a simulation time, read by `hannibal run --faults FILE` (which checks it before anything
//! starts) and played by body-sim (`body-sim --faults FILE`), which applies each event on the
//! first frame at or after its time, so a lockstep run plays it the same every time.
//!
//! The optional run settings (`world`, `seed`, `duration_s`) and the `[[expect]]` checks are for
//! campaigns; a run takes its settings from its flags, but an event after `duration_s` is an
//! error. A fault event's target is a channel (sensor faults) or a joint (`motor-off`,
//! `shaft-shear`). Process events (`kill`, `stop`, `cont`, `restart`) are named as such and
//! refused: the launcher does not play them yet.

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

/// A checked fault timeline, in time order (events of the same time in file order).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct FaultSchedule {
    pub events: Vec<ScheduledFault>,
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

const PROCESS_ACTIONS: [&str; 4] = ["kill", "stop", "cont", "restart"];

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
            let request = event_request(e).map_err(invalid)?;
            events.push(ScheduledFault {
                at_s: e.at_s,
                request,
                line,
            });
        }
        events.sort_by(|a, b| a.at_s.total_cmp(&b.at_s));
        Ok(FaultSchedule { events })
    }

    /// The last event, if there is one.
    pub fn last(&self) -> Option<&ScheduledFault> {
        self.events.last()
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
        a if PROCESS_ACTIONS.contains(&a) => {
            return Err(format!(
                "action `{a}` (a process event) is not played by a fault timeline yet; only `fault` and `clear` are"
            ));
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
        assert_eq!(s.last().map(|e| (e.at_s, e.line)), Some((30.0, 4)));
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
            ("action = \"kill\"\nprocess = \"leg-L2\"\n", "process event"),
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
