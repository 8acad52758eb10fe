//! The low-level fault-tolerance network of one leg (DESIGN §6, paper §7.1 to §7.4, Fig 2), one
//! module per mechanism:
//!
//! - [`leg_state`]: the sensor-state processes, each sensor's reading as a leg state of the
//!   current phase (S_start, S_middle, S_end, S_exception);
//! - [`sensor_model`]: the plausible band of each channel, erratic samples, and the allowed state
//!   sequence of each phase with its timing windows;
//! - [`monitor`]: the sensor monitor of each sensor, checking its readings against the model;
//! - [`consensus`]: the consensus monitors, majority elections among complementary sensors (the
//!   leg state of each phase among the ground-contact sensors; each joint's rate among its
//!   potentiometer, its velocity sensor and its command);
//! - [`pain`]: each sensor's pain and its injury agent (broken, working again: reintegration);
//!   averaging occasional errors out is the paper's retry;
//! - [`recalibration`]: dynamic recalibration of each sensor's DC offset.
//!
//! [`LowLevelNetwork`] ties them together: the leg controller calls it once a frame, between
//! decoding the counts and running the virtual sensors, which then use only the sensors its
//! injury agents declare working (masking and reconfiguration, [`crate::virtual_sensors`]).
//! Only the channels some virtual sensor or the servo uses are monitored: the three
//! potentiometers, the three velocity sensors, the vertical force strain gauge and the ankle.

pub mod consensus;
pub mod leg_state;
pub mod monitor;
pub mod pain;
pub mod recalibration;
pub mod sensor_model;

use ipc_types::{CHANNELS_PER_LEG, Channel, JOINTS_PER_LEG, Joint, StepPhase};
use robot_model::StackConfig;
use robot_model::calibration::ChannelCalibration;
use robot_model::config::{ContactParams, NetworkParams};

use crate::virtual_sensors::{ContactFilters, ContactSensorsWorking};
use consensus::{elect, elect_joint_rate};
use leg_state::{LegState, LoadState};
use monitor::{Check, PhaseRecorder, SensorMonitor};
use pain::{Injury, InjuryAgent};
use recalibration::{RateRecalibration, ZeroLoadRecalibration};
use sensor_model::{
    MAX_WINDOW, joint_follows, joint_gives_way, joint_held, joint_lifted, phase_outcome, phase_plausible,
};

/// The ground-contact consensus's voters: the position sensor (its pain is the shoulder
/// potentiometer's), the vertical force strain gauge and the ankle.
const CONTACT_VOTERS: [Channel; 3] = [Channel::ShoulderPos, Channel::ShoulderForce, Channel::Ankle];
/// The load sensors among them, with their sensor-state processes and recalibration.
const LOAD_SENSORS: [Channel; 2] = [Channel::ShoulderForce, Channel::Ankle];

/// The channels the network watches.
pub fn is_monitored(channel: Channel) -> bool {
    !matches!(channel, Channel::HipForce | Channel::KneeForce)
}

/// What the network needs of one frame.
#[derive(Debug, Clone, Copy)]
pub struct NetworkInput<'a> {
    pub counts: &'a [u8; CHANNELS_PER_LEG],
    /// Simulation time of the frame (s).
    pub now_s: f64,
    pub phase: StepPhase,
    /// Progress through the phase as the walker commands it (0..1).
    pub progress: f32,
    /// The step-in-hole virtual sensor's last decision.
    pub in_hole: bool,
    /// The ground-contact virtual sensor's filters on this frame.
    pub filters: &'a ContactFilters,
    /// Sensed and commanded joint angles (rad).
    pub joint_angle: [f32; JOINTS_PER_LEG],
    pub commanded_angle: [f32; JOINTS_PER_LEG],
    /// How far the sensed foot is from where it is servoed (m).
    pub foot_off_target_m: f32,
}

/// The kinds of check that excite or inhibit a sensor's pain.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CheckKind {
    /// The sensor model of a driven joint: it follows its command in the air.
    Following,
    /// The sensor monitor's window of samples (band, spikes).
    Samples,
    /// The sensor monitor's phase check against the sensor model.
    Phase,
    /// The ground-contact consensus of a phase.
    ContactConsensus,
    /// The joint-rate consensus of a window.
    RateConsensus,
}

/// An injury agent's declaration.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct InjuryEvent {
    pub channel: Channel,
    pub injury: Injury,
}

/// One window of a joint's potentiometer, velocity and command, for its rate election.
#[derive(Debug, Clone, Copy)]
struct RateWindow {
    potentiometer: [u8; MAX_WINDOW],
    velocity: [u8; MAX_WINDOW],
    commanded: [f32; MAX_WINDOW],
    len: usize,
    /// The velocity's residual (counts) of the last window, if it failed.
    failed_residual: Option<f32>,
}

impl Default for RateWindow {
    fn default() -> Self {
        RateWindow {
            potentiometer: [0; MAX_WINDOW],
            velocity: [0; MAX_WINDOW],
            commanded: [0.0; MAX_WINDOW],
            len: 0,
            failed_residual: None,
        }
    }
}

fn median3(a: u8, b: u8, c: u8) -> f32 {
    a.max(b).min(a.min(b).max(c)) as f32
}

/// A joint through a lift and swing, for its sensor model ([`joint_follows`]).
#[derive(Debug, Clone, Copy, PartialEq)]
struct Follow {
    /// The command as a working joint would follow it.
    ideal: f32,
    /// The closest the joint has been to it (rad).
    closest: f32,
    /// How far it has moved (rad).
    moved: f32,
    /// The joint was found not following in this lift and swing.
    failed: bool,
}

impl Follow {
    /// At the lift's first window: the joint `angle` under `command`.
    fn new(command: f32, angle: f32) -> Self {
        Follow {
            ideal: command,
            closest: (command - angle).abs(),
            moved: 0.0,
            failed: false,
        }
    }

    /// A window of the lift and swing ([`joint_follows`]). A working joint follows its command
    /// as a servo does: at most `max_step` a window (its motor's no-load speed), and lagging like
    /// a first-order system (`smoothing` of the way a window), so a command that jumps is not
    /// held against it. A joint found not following in this lift and swing is not found
    /// following in it again (a limp joint meets a command that comes back down to it).
    fn window(
        &mut self,
        command: f32,
        angle: f32,
        max_step: f32,
        smoothing: f32,
        params: &NetworkParams,
    ) -> Option<bool> {
        let step = ((command - self.ideal) * smoothing).clamp(-max_step, max_step);
        self.ideal += step;
        self.moved += step.abs();
        let lag = (self.ideal - angle).abs();
        self.closest = self.closest.min(lag);
        let verdict = joint_follows(self.moved, lag - self.closest, params);
        self.failed |= verdict == Some(false);
        verdict.filter(|ok| !(*ok && self.failed))
    }
}

/// The low-level network of one leg.
#[derive(Debug, Clone)]
pub struct LowLevelNetwork {
    params: NetworkParams,
    contact: ContactParams,
    calibration: [ChannelCalibration; CHANNELS_PER_LEG],
    frame_dt: f32,
    agents: [InjuryAgent; CHANNELS_PER_LEG],
    monitors: [Option<SensorMonitor>; CHANNELS_PER_LEG],
    load_states: [LoadState; 2],
    contact_phases: [PhaseRecorder; 3],
    load_recalibration: [ZeroLoadRecalibration; 2],
    rate_windows: [RateWindow; JOINTS_PER_LEG],
    rate_recalibration: [RateRecalibration; JOINTS_PER_LEG],
    phase: Option<StepPhase>,
    frames_in_phase: u32,
    offsets: [f32; CHANNELS_PER_LEG],
    events: Vec<InjuryEvent>,
    /// A window of the sensor's samples failed since its phase record was last judged, and since
    /// its last rate window: a sensor giving erratic readings has not behaved through either,
    /// whatever they come to.
    erratic_in_phase: [bool; CHANNELS_PER_LEG],
    erratic_in_window: [bool; CHANNELS_PER_LEG],
    /// Each joint's sensed angle on the last frame (rad).
    last_angle: [f32; JOINTS_PER_LEG],
    /// The current phase is the swing of a step that began with a lift (not a leg held up out of
    /// the way, nor a swing that goes on from the ground).
    swing_after_lift: bool,
    /// Per joint through the current lift and swing (from its first window): see [`Follow`].
    follow: [Option<Follow>; JOINTS_PER_LEG],
    /// Per joint: its last judgement found it not following its command. Until one finds it
    /// following again (moving with its command in the air, or held where it is commanded while
    /// the leg is held up), nothing else its potentiometer passes is evidence that it works: its
    /// agreement with its velocity sensor is the derivative of its own signal, and a dead
    /// actuator leaves the potentiometer reading true.
    not_following: [bool; JOINTS_PER_LEG],
    /// Per joint: its potentiometer's last window of samples failed, and its last rate election
    /// against its velocity sensor: evidence that the potentiometer lies.
    samples_failed: [bool; JOINTS_PER_LEG],
    rate_failed: [bool; JOINTS_PER_LEG],
    /// Simulation time of the frame being taken in (s).
    now_s: f64,
    /// Per joint: since when its command has been still (s); a joint held still is judged
    /// only `network.follow_settle_s` after, once its servo has brought it there.
    command_still_since: [f64; JOINTS_PER_LEG],
    /// No joint is judged by its sensor model before this (s): the leg-proc did not run for a
    /// while (stopped, or started in the middle of a run), and its leg was limp meanwhile.
    follow_from_s: f64,
    /// No joint moves faster than its motor's no-load speed (rad/s).
    max_joint_rate_rad_s: f32,
    /// Per load sensor: frames in a row its reading has been outside its plausible band.
    implausible_frames: [u32; 2],
}

impl LowLevelNetwork {
    pub fn new(config: &StackConfig) -> Self {
        let params = config.network.clone();
        let calibration = std::array::from_fn(|i| ChannelCalibration::nominal(&config.sensors, Channel::ALL[i]));
        let monitors = std::array::from_fn(|i| {
            is_monitored(Channel::ALL[i]).then(|| {
                SensorMonitor::new(
                    params.band_low_counts[i],
                    params.band_high_counts[i],
                    params.loaded_spike_counts[i],
                )
            })
        });
        LowLevelNetwork {
            load_recalibration: LOAD_SENSORS.map(|c| ZeroLoadRecalibration::new(calibration[c.index()].offset)),
            params,
            contact: config.contact.clone(),
            calibration,
            frame_dt: config.rates.frame_dt() as f32,
            max_joint_rate_rad_s: config.motor.no_load_speed_rad_s,
            agents: Default::default(),
            monitors,
            load_states: Default::default(),
            contact_phases: Default::default(),
            rate_windows: Default::default(),
            rate_recalibration: Default::default(),
            phase: None,
            frames_in_phase: 0,
            offsets: [0.0; CHANNELS_PER_LEG],
            implausible_frames: [0; 2],
            events: Vec::new(),
            erratic_in_phase: [false; CHANNELS_PER_LEG],
            erratic_in_window: [false; CHANNELS_PER_LEG],
            last_angle: [0.0; JOINTS_PER_LEG],
            follow: [None; JOINTS_PER_LEG],
            swing_after_lift: false,
            not_following: [false; JOINTS_PER_LEG],
            samples_failed: [false; JOINTS_PER_LEG],
            rate_failed: [false; JOINTS_PER_LEG],
            now_s: 0.0,
            command_still_since: [0.0; JOINTS_PER_LEG],
            follow_from_s: 0.0,
        }
    }

    /// True while the channel's injury agent holds it broken.
    pub fn is_broken(&self, channel: Channel) -> bool {
        self.agents[channel.index()].is_broken()
    }

    /// Whether the servo may go on using `joint`'s potentiometer: it works, or it is declared
    /// broken only because its joint does not follow its command (a lost actuator, paper
    /// §7.5.1: the potentiometer still reads where the joint is), its samples holding and it
    /// agreeing with its velocity sensor. One that lies is dead-reckoned instead
    /// ([`crate::sensing::Decoder`]).
    pub fn potentiometer_usable(&self, joint: Joint) -> bool {
        let j = joint.index();
        !self.is_broken(Channel::position_of(joint))
            || (self.not_following[j] && !self.samples_failed[j] && !self.rate_failed[j])
    }

    /// `joint` was last found not following its command (its actuator is lost, or its
    /// potentiometer lies).
    pub fn not_following(&self, joint: Joint) -> bool {
        self.not_following[joint.index()]
    }

    /// Bit i set: channel i is broken.
    pub fn broken_mask(&self) -> u16 {
        (0..CHANNELS_PER_LEG).fold(0, |m, i| m | ((self.agents[i].is_broken() as u16) << i))
    }

    /// Every channel's pain, 0..=15.
    pub fn pains(&self) -> [u8; CHANNELS_PER_LEG] {
        self.agents.map(|a| a.pain())
    }

    /// Every channel's recalibrated DC offset (counts), for the decoder to subtract.
    pub fn offsets(&self) -> [f32; CHANNELS_PER_LEG] {
        self.offsets
    }

    /// Which of the ground-contact virtual sensor's sensors work (masking, reconfiguration).
    pub fn contact_sensors_working(&self) -> ContactSensorsWorking {
        ContactSensorsWorking {
            position: !self.is_broken(Channel::ShoulderPos) && !self.is_broken(Channel::ShoulderVel),
            force: !self.is_broken(Channel::ShoulderForce),
            ankle: !self.is_broken(Channel::Ankle),
        }
    }

    /// A reading of `channel` inside its plausible band (`network.band_low_counts` ..
    /// `band_high_counts`).
    fn in_band(&self, channel: Channel, counts: u8) -> bool {
        let i = channel.index();
        (self.params.band_low_counts[i]..=self.params.band_high_counts[i]).contains(&counts)
    }

    /// The sensors the ground-contact decision uses now (masking): the working ones, but for a
    /// load sensor that has read outside its plausible band for `network.implausible_frames` frames
    /// in a row. A wire that broke in a step-down reads its rail at once, long before its injury
    /// agent has the evidence to declare it broken: meanwhile its rail would vote "unloaded" in
    /// the landing, and the leg would press on, stiffly, lifting the body, until the other
    /// sensors outvote it. (The consensus still hears it: its verdict is the injury agent's.)
    pub fn contact_sensors_usable(&self) -> ContactSensorsWorking {
        let mut usable = self.contact_sensors_working();
        let plausible = |k: usize| self.implausible_frames[k] < self.params.implausible_frames;
        usable.force &= plausible(0);
        usable.ankle &= plausible(1);
        usable
    }

    fn check(&mut self, channel: Channel, kind: CheckKind, check: Check) {
        let i = channel.index();
        if let Some(j) = channel.potentiometer_joint() {
            match kind {
                CheckKind::Samples => self.samples_failed[j.index()] = check == Check::Failed,
                CheckKind::RateConsensus => self.rate_failed[j.index()] = check == Check::Failed,
                _ => {}
            }
        }
        match (kind, check) {
            (CheckKind::Samples, Check::Failed) => {
                self.erratic_in_phase[i] = true;
                self.erratic_in_window[i] = true;
            }
            (CheckKind::Phase | CheckKind::ContactConsensus, Check::Passed) if self.erratic_in_phase[i] => return,
            (CheckKind::RateConsensus, Check::Passed) if self.erratic_in_window[i] => return,
            (kind, Check::Passed)
                if kind != CheckKind::Following
                    && channel
                        .potentiometer_joint()
                        .is_some_and(|j| self.not_following[j.index()]) =>
            {
                return;
            }
            _ => {}
        }
        let agent = &mut self.agents[channel.index()];
        let injury = match check {
            Check::Passed if kind == CheckKind::Samples => agent.inhibit_by(self.params.window_inhibit, &self.params),
            Check::Passed => agent.inhibit(&self.params),
            Check::Failed => agent.excite(&self.params),
        };
        if let Some(injury) = injury {
            if injury == Injury::Broken
                && let Some(k) = LOAD_SENSORS.iter().position(|c| *c == channel)
            {
                self.load_recalibration[k].forget_drift();
            }
            // The velocity sensor's recalibration was judged by this potentiometer.
            if injury == Injury::Broken
                && let Some(joint) = channel.potentiometer_joint()
            {
                self.rate_recalibration[joint.index()].undo_last_cycle();
            }
            self.events.push(InjuryEvent { channel, injury });
        }
    }

    /// What the injury agents declared on the last frame.
    pub fn events(&self) -> &[InjuryEvent] {
        &self.events
    }

    /// One frame; what the injury agents declared on it is in [`Self::events`].
    pub fn update(&mut self, input: &NetworkInput) {
        self.events.clear();
        // A gap in the frames: this leg-proc did not run (stopped, or started late), and its leg
        // had no drive meanwhile. Its joints are judged again once the servo has them back.
        if input.now_s - self.now_s > 3.0 * self.frame_dt as f64 {
            self.follow = [None; JOINTS_PER_LEG];
            self.follow_from_s = input.now_s + self.params.follow_settle_s as f64;
        }
        self.now_s = input.now_s;
        if self.phase != Some(input.phase) {
            // A lift and swing starts afresh: at a lift, or at a swing that goes on from the
            // ground (the walk caught the body with this foot mid-step, then let it go on), whose
            // command starts where the interrupted swing's left off.
            let swing_from_ground = input.phase == StepPhase::Swing && self.phase != Some(StepPhase::Lift);
            if input.phase == StepPhase::Lift || swing_from_ground {
                self.follow = [None; JOINTS_PER_LEG];
            }
            self.swing_after_lift = input.phase == StepPhase::Swing && !swing_from_ground;
            self.phase = Some(input.phase);
            self.frames_in_phase = 0;
        }
        self.frames_in_phase += 1;
        for (k, channel) in LOAD_SENSORS.iter().enumerate() {
            let plausible = self.in_band(*channel, input.counts[channel.index()]);
            self.implausible_frames[k] = if plausible { 0 } else { self.implausible_frames[k] + 1 };
        }
        self.monitor_samples(input.counts, self.in_air());
        self.contact_consensus(input);
        self.rate_consensus(input);
        self.recalibrate(input);
    }

    /// The foot is in the settled part of a swing: the load sensors read zero load, quietly.
    fn in_air(&self) -> bool {
        self.phase == Some(StepPhase::Swing) && self.frames_in_phase > self.params.phase_settle_frames
    }

    /// The sensor monitors' window checks; `in_air`: the foot is in the settled part of a swing.
    fn monitor_samples(&mut self, counts: &[u8; CHANNELS_PER_LEG], in_air: bool) {
        for &channel in Channel::ALL {
            let i = channel.index();
            let quiet = in_air || !LOAD_SENSORS.contains(&channel);
            let Some(monitor) = self.monitors[i].as_mut() else {
                continue;
            };
            let Some(check) = monitor.sample(counts[i], quiet, &self.params) else {
                continue;
            };
            // A load sensor's erratic windows excite its pain once a phase: a burst of chatter as
            // a foot lets go is one discrepancy, not one per window. A reading on a rail is not
            // chatter: every such window counts.
            let repeated = check == Check::Failed
                && LOAD_SENSORS.contains(&channel)
                && self.erratic_in_phase[i]
                && !monitor.railed();
            if repeated {
                continue;
            }
            self.check(channel, CheckKind::Samples, check);
        }
    }

    fn load_value(&self, channel: Channel, counts: &[u8; CHANNELS_PER_LEG]) -> f32 {
        let i = channel.index();
        self.calibration[i].to_value(counts[i] as f32 - self.offsets[i])
    }

    /// The sensor-state processes of the ground-contact sensors, their phase checks by the sensor
    /// model, and the consensus monitor of each phase.
    fn contact_consensus(&mut self, input: &NetworkInput) {
        let p = &self.params;
        let thresholds = [self.contact.force_relaxed_n, self.contact.ankle_relaxed_m];
        let mut loaded = [false; 2];
        for (k, channel) in LOAD_SENSORS.iter().enumerate() {
            let value = self.load_value(*channel, input.counts);
            let on = thresholds[k];
            loaded[k] = self.load_states[k].update(value, on, on * p.unloaded_fraction, p.load_debounce_frames);
        }
        let tracking = (input.joint_angle[1] - input.commanded_angle[1]).abs() < p.position_track_rad;
        let filters = *input.filters;
        let position_state = move |phase: StepPhase| match phase {
            StepPhase::StepDown if filters.position_at_bottom => LegState::Exception,
            StepPhase::StepDown if filters.position_relaxed => LegState::End,
            StepPhase::StepDown => LegState::Start,
            StepPhase::Lift => {
                if tracking {
                    LegState::End
                } else {
                    LegState::Start
                }
            }
            StepPhase::Swing | StepPhase::Stance => {
                if tracking {
                    LegState::Middle
                } else {
                    LegState::Exception
                }
            }
        };
        let in_hole = input.in_hole;
        let on_rail = |c: Channel| matches!(input.counts[c.index()], 0 | 255);
        // A stance is judged in parts.
        let part = if input.phase == StepPhase::Stance {
            let parts = p.stance_parts.max(1);
            ((input.progress.clamp(0.0, 1.0) * parts as f32) as u32).min(parts - 1) as u8
        } else {
            0
        };
        let mut finished = [None; 3];
        finished[0] = self.contact_phases[0].push(input.phase, part, position_state, on_rail(Channel::ShoulderPos), p);
        for k in 0..2 {
            let l = loaded[k];
            let railed = on_rail(LOAD_SENSORS[k]);
            finished[k + 1] =
                self.contact_phases[k + 1].push(input.phase, part, |ph| LegState::of_load(ph, l, in_hole), railed, p);
        }
        let Some((phase, _)) = finished[0] else { return };
        // The sensor model's check of each load sensor's phase: its sequence of states, and no
        // more spikes over the phase than a chattering contact load gives.
        for (k, channel) in LOAD_SENSORS.iter().enumerate() {
            let spikes = self.monitors[channel.index()].as_mut().map_or(0, |m| m.take_spikes());
            if let Some((_, record)) = finished[k + 1]
                && let Some(plausible) = phase_plausible(phase, &record, &self.params)
            {
                let allowed = (self.params.phase_spike_rate * record.frames as f32).max(self.params.phase_spikes_min);
                let ok = plausible && spikes as f32 <= allowed;
                // A pass read wholly on a rail is no evidence: a dead wire reads it too.
                if ok && !record.off_rail {
                    continue;
                }
                self.check(*channel, CheckKind::Phase, Check::of(ok));
            }
        }
        // The consensus of the phase: the working sensors elect the leg state; every sensor with
        // a vote, broken or not, is judged against it (a broken one that agrees again is on its
        // way to reintegration).
        let working = self.contact_sensors_working();
        let works = [working.position, working.force, working.ankle];
        let outcomes: [Option<LegState>; 3] =
            std::array::from_fn(|k| finished[k].and_then(|(_, r)| phase_outcome(phase, &r, &self.params)));
        let votes: Vec<(usize, Option<LegState>)> = (0..3).filter(|&k| works[k]).map(|k| (k, outcomes[k])).collect();
        // Two working sensors that disagree tie; the sensor model breaks the tie when it finds
        // one of their phases plausible and the other's not.
        let plausible = |k: usize| finished[k].and_then(|(_, r)| phase_plausible(phase, &r, &self.params));
        let elected = elect(&votes).map(|e| e.state).or_else(|| match votes.as_slice() {
            [(a, Some(sa)), (b, Some(sb))] if sa != sb => match (plausible(*a), plausible(*b)) {
                (Some(true), Some(false)) => Some(*sa),
                (Some(false), Some(true)) => Some(*sb),
                _ => None,
            },
            _ => None,
        });
        if let Some(elected) = elected {
            for k in 0..3 {
                let Some(state) = outcomes[k] else { continue };
                let agrees = state == elected;
                // Agreement read wholly on a rail is no evidence: a dead wire reads it too.
                let off_rail = finished[k].is_some_and(|(_, r)| r.off_rail);
                if off_rail || !agrees {
                    self.check(CONTACT_VOTERS[k], CheckKind::ContactConsensus, Check::of(agrees));
                }
            }
        }
        for channel in CONTACT_VOTERS {
            self.erratic_in_phase[channel.index()] = false;
        }
    }

    /// The sensor model of driven joint `j` over a window of `window_s` (paper §7.5.1): it
    /// follows its command through the lift and swing, is where it is held still in the air, and
    /// (failing only) does not give way in stance. `angle`: where its potentiometer sees it;
    /// `command`: where it is commanded; `moving`: the command moved over the window.
    fn judge_following(
        &mut self,
        j: usize,
        input: &NetworkInput,
        moving: bool,
        angle: f32,
        command: f32,
        window_s: f32,
    ) -> Option<bool> {
        if moving {
            self.command_still_since[j] = input.now_s;
        }
        let in_air = matches!(input.phase, StepPhase::Lift | StepPhase::Swing);
        let p = &self.params;
        if input.now_s < self.follow_from_s {
            None
        } else if j == Joint::Shoulder.index() && self.swing_after_lift && self.frames_in_phase >= p.window_frames {
            // The shoulder lifts the leg: once the lift is over, it holds the foot up.
            Some(joint_lifted(angle - command, p))
        } else if in_air && moving {
            let max_step = self.max_joint_rate_rad_s * window_s;
            let smoothing = 1.0 - (-window_s / p.follow_time_constant_s).exp();
            self.follow[j]
                .get_or_insert_with(|| Follow::new(command, angle))
                .window(command, angle, max_step, smoothing, p)
        } else if in_air && input.now_s - self.command_still_since[j] >= p.follow_settle_s as f64 {
            Some(joint_held(angle - command, p))
        } else if input.phase == StepPhase::Stance && self.frames_in_phase > p.phase_settle_frames {
            joint_gives_way(angle - command, input.foot_off_target_m, p).then_some(false)
        } else {
            None
        }
    }

    /// Each joint's rate election over a window, and the velocity sensors' recalibration.
    fn rate_consensus(&mut self, input: &NetworkInput) {
        let n = (self.params.window_frames as usize).clamp(4, MAX_WINDOW);
        for &joint in Joint::ALL {
            let j = joint.index();
            let (pot, vel) = (Channel::position_of(joint), Channel::velocity_of(joint));
            let w = &mut self.rate_windows[j];
            w.potentiometer[w.len] = input.counts[pot.index()];
            w.velocity[w.len] = input.counts[vel.index()];
            w.commanded[w.len] = input.commanded_angle[j];
            w.len += 1;
            if w.len < n {
                continue;
            }
            w.len = 0;
            let w = *w;
            let (pc, vc) = (self.calibration[pot.index()], self.calibration[vel.index()]);
            // The potentiometer's change between the medians of the window's first and last three
            // samples, whose middles lie n - 3 frames apart.
            let span = (n - 3) as f32 * self.frame_dt;
            let first = median3(w.potentiometer[0], w.potentiometer[1], w.potentiometer[2]);
            let last = median3(w.potentiometer[n - 3], w.potentiometer[n - 2], w.potentiometer[n - 1]);
            let pot_rate = (last - first) / pc.gain / span;
            // The velocity reading between those middles, without its highest and lowest sample.
            let v = &w.velocity[1..n - 1];
            let sum: f32 = v.iter().map(|&c| c as f32).sum();
            let (lo, hi) = (
                *v.iter().min().unwrap_or(&0) as f32,
                *v.iter().max().unwrap_or(&0) as f32,
            );
            let vel_counts = (sum - lo - hi) / (v.len() - 2) as f32;
            let residual = vel_counts - vc.offset - pot_rate * vc.gain;
            let vel_rate = vc.to_value(vel_counts - self.rate_recalibration[j].offset(input.now_s, &self.params));
            let commanded = (w.commanded[n - 1] - w.commanded[0]) / ((n - 1) as f32 * self.frame_dt);
            let moving = (commanded * span).abs() > 0.01 * self.params.follow_min_path_rad;
            let (angle, command) = (pc.to_value(last), w.commanded[n - 1]);
            let judged = self.judge_following(j, input, moving, angle, command, n as f32 * self.frame_dt);
            if let Some(ok) = judged {
                self.not_following[j] = !ok;
                self.check(pot, CheckKind::Following, Check::of(ok));
            }
            let (pot_ok, vel_ok) = (!self.is_broken(pot), !self.is_broken(vel));
            let p = &self.params;
            let mut verdict = elect_joint_rate(
                pot_ok.then_some(pot_rate),
                vel_ok.then_some(vel_rate),
                commanded,
                p.rate_tolerance_rad_s,
                p.rate_command_tolerance_rad_s,
            );
            // A broken sensor has no vote, but is judged against the working one, so that it is
            // reintegrated once it agrees again.
            match (pot_ok, vel_ok) {
                (true, false) => verdict.velocity = Some((vel_rate - pot_rate).abs() <= p.rate_tolerance_rad_s),
                (false, true) => verdict.potentiometer = Some((pot_rate - vel_rate).abs() <= p.rate_tolerance_rad_s),
                _ => {}
            }
            let mut velocity_check = verdict.velocity;
            match verdict.velocity {
                Some(true) if verdict.potentiometer == Some(true) => {
                    self.rate_windows[j].failed_residual = None;
                }
                // (Only against a working potentiometer whose window was clean: a residual
                // against a dead one is no offset.)
                Some(false) if !pot_ok || self.erratic_in_window[pot.index()] => {
                    self.rate_windows[j].failed_residual = None;
                }
                Some(false) => {
                    // A steady residual two windows running is a DC step: recalibrated.
                    if let Some(before) = self.rate_windows[j].failed_residual
                        && (residual - before).abs() <= self.params.rate_step_agree_counts
                        && residual.abs() <= self.params.recalibration_max_counts
                    {
                        self.rate_recalibration[j].step_to(0.5 * (residual + before), input.now_s, &self.params);
                        velocity_check = Some(true);
                        self.rate_windows[j].failed_residual = None;
                    } else {
                        self.rate_windows[j].failed_residual = Some(residual);
                    }
                }
                _ => {}
            }
            if let Some(ok) = verdict.potentiometer {
                self.check(pot, CheckKind::RateConsensus, Check::of(ok));
            }
            if let Some(ok) = velocity_check {
                self.check(vel, CheckKind::RateConsensus, Check::of(ok));
            }
            self.erratic_in_window[pot.index()] = false;
            self.erratic_in_window[vel.index()] = false;
        }
    }

    /// The load sensors' recalibration in the air, and every offset for the decoder.
    fn recalibrate(&mut self, input: &NetworkInput) {
        let p = &self.params;
        let in_air = self.in_air();
        for (k, channel) in LOAD_SENSORS.iter().enumerate() {
            let i = channel.index();
            let c = input.counts[i];
            let usable = !self.agents[i].is_broken() && self.in_band(*channel, c);
            self.load_recalibration[k].update(c, in_air, usable, input.now_s, p);
            self.offsets[i] = self.load_recalibration[k].offset(input.now_s, p);
        }
        // The velocity sensors, cycle by cycle: a cycle begins as the leg lifts.
        let lift_begins = input.phase == StepPhase::Lift && self.frames_in_phase == 1;
        for &joint in Joint::ALL {
            let j = joint.index();
            let vel = Channel::velocity_of(joint);
            let i = vel.index();
            let c = input.counts[i];
            let r = &mut self.rate_recalibration[j];
            if lift_begins {
                let vc = self.calibration[i];
                r.cycle(input.joint_angle[j], input.now_s, vc.offset, vc.gain, p);
            }
            // A clipped reading (on a rail) stands for what the potentiometer's change says the
            // sensor would have read (noisy, but it keeps the cycle's integral unbiased); a
            // broken sensor, or a broken potentiometer to judge it by, spoils the cycle.
            let vc = self.calibration[i];
            if self.agents[i].is_broken() || self.agents[Channel::position_of(joint).index()].is_broken() {
                r.spoil();
            } else if matches!(c, 0 | 255) {
                let rate = (input.joint_angle[j] - self.last_angle[j]) / self.frame_dt;
                r.sample(vc.to_counts(rate) + r.offset(input.now_s, p));
            } else {
                r.sample(c as f32);
            }
            self.last_angle[j] = input.joint_angle[j];
            self.offsets[i] = r.offset(input.now_s, p);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Feeds the network one leg's frames: the phase, the shoulder's command and where the joint
    /// really is (the other joints held still), with its potentiometer and velocity sensor read
    /// as a working sensor reads them.
    struct Leg {
        network: LowLevelNetwork,
        config: StackConfig,
        now_s: f64,
        angle: f32,
    }

    impl Leg {
        fn new() -> Self {
            let config = StackConfig::default();
            Leg {
                network: LowLevelNetwork::new(&config),
                config,
                now_s: 0.0,
                angle: 0.3,
            }
        }

        fn frames(
            &mut self,
            phase: StepPhase,
            seconds: f64,
            command: impl Fn(f64) -> f32,
            angle: impl Fn(f64, f32) -> f32,
        ) {
            let dt = self.config.rates.frame_dt();
            let start = self.now_s;
            while self.now_s < start + seconds {
                let t = self.now_s - start;
                let new_angle = angle(t, self.angle);
                let rate = (new_angle - self.angle) / dt as f32;
                self.angle = new_angle;
                let mut angles = [0.0, 0.3, 1.5];
                angles[Joint::Shoulder.index()] = self.angle;
                let mut commanded = angles;
                commanded[Joint::Shoulder.index()] = command(t);
                // Every channel at zero (an unloaded foot), then the joints' readings.
                let mut counts: [u8; CHANNELS_PER_LEG] = std::array::from_fn(|c| {
                    let c = ChannelCalibration::nominal(&self.config.sensors, Channel::ALL[c]).to_counts(0.0);
                    c.round().clamp(0.0, 255.0) as u8
                });
                for joint in Joint::ALL {
                    let j = joint.index();
                    let joint_rate = if *joint == Joint::Shoulder { rate } else { 0.0 };
                    for (channel, value) in [
                        (Channel::position_of(*joint), angles[j]),
                        (Channel::velocity_of(*joint), joint_rate),
                    ] {
                        let c = ChannelCalibration::nominal(&self.config.sensors, channel).to_counts(value);
                        counts[channel.index()] = c.round().clamp(0.0, 255.0) as u8;
                    }
                }
                self.network.update(&NetworkInput {
                    counts: &counts,
                    now_s: self.now_s,
                    phase,
                    progress: (t / seconds) as f32,
                    in_hole: false,
                    filters: &ContactFilters::default(),
                    joint_angle: angles,
                    commanded_angle: commanded,
                    // The foot moves about 0.1 m for each radian of a joint's error.
                    foot_off_target_m: 0.1
                        * angles
                            .iter()
                            .zip(&commanded)
                            .map(|(a, c)| (a - c).abs())
                            .fold(0.0, f32::max),
                });
                self.now_s += dt;
            }
        }
    }

    /// A foot that could not lift (the body leaned on it as a neighbour slipped) is caught where
    /// it stands; its step then goes on from the ground with a swing, whose joints follow their
    /// commands: that swing is judged afresh, not as the end of the lift that failed.
    #[test]
    fn a_swing_that_goes_on_from_the_ground_is_judged_afresh() {
        let mut leg = Leg::new();
        let (down, up) = (0.3, 1.2);
        leg.frames(StepPhase::Stance, 1.0, |_| down, |_, a| a);
        // The lift: commanded up, held down.
        leg.frames(
            StepPhase::Lift,
            0.2,
            |t| down + (up - down) * (t / 0.2).min(1.0) as f32,
            |_, a| a,
        );
        assert!(
            leg.network.not_following(Joint::Shoulder),
            "held down, it does not follow"
        );
        // Caught: standing, its command back where it stands.
        leg.frames(StepPhase::Stance, 0.3, |_| down, |_, a| a);
        // The swing goes on from the ground: commanded up at once and then forward, the joint
        // follows as a working servo does.
        let swing = |t: f64| up - 0.4 * (t / 0.3) as f32;
        leg.frames(StepPhase::Swing, 0.3, swing, |t, a| a + (swing(t) - a) * 0.2);
        assert!(
            !leg.network.not_following(Joint::Shoulder),
            "the swing from the ground followed its command"
        );
    }
}
