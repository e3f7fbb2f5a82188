//! A node's health as `/diagnostics` reports it, measured by the DDS loop for every node
//! alike: how old each input is, what went wrong recently ([`Incident`]s, reasoner
//! failures, fallbacks) and how long negotiations took. Plain code with the clock passed
//! in, so the levels are unit-tested; `run.rs` feeds it and publishes
//! [`Health::report`] once a second, `convert::diagnostics_msg` makes the message.
//!
//! Levels (docs/NODES.md, "Diagnostics"): an input that has arrived and then stays away
//! longer than [`INPUT_WARN`] is WARN, longer than [`INPUT_ERROR`] ERROR; no map
//! [`MAP_WARN`] after start is WARN. Any rejected message, missed deadline, reasoner
//! failure or fallback within the last [`WINDOW`] is WARN; [`ERROR_COUNT`] or more missed
//! deadlines there, or that many reasoner calls with none usable, is ERROR.

use std::collections::{BTreeMap, VecDeque};
use std::time::{Duration, Instant};

use v2x_msgs::diagnostic_msgs::DiagnosticStatus;
use v2x_msgs::msg::{self, NegotiationRecord};

use crate::io::{Event, Incident, Input, Outputs};

/// Age of a streamed input (states, groups) above which it is WARN.
pub const INPUT_WARN: Duration = Duration::from_secs(2);
/// Age of a streamed input above which it is ERROR.
pub const INPUT_ERROR: Duration = Duration::from_secs(10);
/// Time after start without a map above which the inputs are WARN.
pub const MAP_WARN: Duration = Duration::from_secs(10);
/// How far back the recent incidents are counted.
pub const WINDOW: Duration = Duration::from_secs(10);
/// Incidents of one kind within [`WINDOW`] that make the level ERROR.
pub const ERROR_COUNT: usize = 3;

/// A `diagnostic_msgs/DiagnosticStatus` level.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
pub enum HealthLevel {
    /// Working as intended.
    Ok,
    /// Degraded: decisions fell back or input was refused or late.
    Warn,
    /// Not working: inputs gone, deadlines missed again and again.
    Error,
}

impl HealthLevel {
    /// The `DiagnosticStatus.level` byte.
    pub fn code(self) -> u8 {
        match self {
            Self::Ok => DiagnosticStatus::OK,
            Self::Warn => DiagnosticStatus::WARN,
            Self::Error => DiagnosticStatus::ERROR,
        }
    }
}

/// One component's status: a `diagnostic_msgs/DiagnosticStatus` without the message types.
#[derive(Debug, Clone, PartialEq)]
pub struct Status {
    /// How well it works.
    pub level: HealthLevel,
    /// What it is about, e.g. `"inputs"`; `/diagnostics` names it `"<node>: <component>"`.
    pub component: String,
    /// One line saying why the level is what it is.
    pub message: String,
    /// Figures, as key and value text.
    pub values: Vec<(String, String)>,
}

impl Status {
    /// The status of `component` from what was found wrong with it: the worst level
    /// found, with the lines of that level as its message; OK with `ok_message` if
    /// nothing was.
    pub fn assess(
        component: &str,
        findings: Vec<(HealthLevel, String)>,
        ok_message: &str,
        values: Vec<(String, String)>,
    ) -> Self {
        let level = findings
            .iter()
            .map(|(l, _)| *l)
            .max()
            .unwrap_or(HealthLevel::Ok);
        let message = if findings.is_empty() {
            ok_message.to_string()
        } else {
            let mut worst: Vec<&str> = findings
                .iter()
                .filter(|(l, _)| *l == level)
                .map(|(_, m)| m.as_str())
                .collect();
            worst.dedup();
            worst.join("; ")
        };
        Self {
            level,
            component: component.to_string(),
            message,
            values,
        }
    }
}

/// Times of one kind of event: the total and those of the last [`WINDOW`].
#[derive(Debug, Default)]
struct Tally {
    total: u64,
    recent: VecDeque<Instant>,
}

impl Tally {
    fn add(&mut self, now: Instant) {
        self.total += 1;
        self.recent.push_back(now);
    }

    fn recent(&mut self, now: Instant) -> usize {
        while self
            .recent
            .front()
            .is_some_and(|t| now.duration_since(*t) > WINDOW)
        {
            self.recent.pop_front();
        }
        self.recent.len()
    }
}

#[derive(Debug)]
struct InputSeen {
    input: Input,
    count: u64,
    last: Option<Instant>,
}

/// What the DDS loop has seen of one node, see the module docs.
#[derive(Debug)]
pub struct Health {
    started: Instant,
    inputs: Vec<InputSeen>,
    rejected: Tally,
    misses: Tally,
    fallbacks: Tally,
    reasoner_calls: Tally,
    reasoner_errors: Tally,
    /// When each division was first seen, until it is settled.
    divisions: BTreeMap<u32, Instant>,
    settled: u64,
    last_latency: Option<Duration>,
    max_latency: Duration,
    max_handle: Duration,
}

fn topic_name(input: Input) -> &'static str {
    match input {
        Input::Map => "/v2x/map",
        Input::States => "/v2x/vehicle_states",
        Input::Groups => "/v2x/groups",
        Input::Viewpoints => "/v2x/negotiation/viewpoints",
        Input::LocalOrders => "/v2x/negotiation/local_orders",
        Input::PassOrder => "/v2x/pass_order",
    }
}

fn input_of(event: &Event) -> Input {
    match event {
        Event::Map(_) => Input::Map,
        Event::States(_) => Input::States,
        Event::Groups(_) => Input::Groups,
        Event::Viewpoint(_) => Input::Viewpoints,
        Event::LocalOrder(_) => Input::LocalOrders,
        Event::PassOrder(_) => Input::PassOrder,
    }
}

fn secs(d: Duration) -> String {
    format!("{:.3}", d.as_secs_f64())
}

impl Health {
    /// A node that takes `inputs`, started at `now`.
    pub fn new(inputs: &[Input], now: Instant) -> Self {
        Self {
            started: now,
            inputs: inputs
                .iter()
                .map(|&input| InputSeen {
                    input,
                    count: 0,
                    last: None,
                })
                .collect(),
            rejected: Tally::default(),
            misses: Tally::default(),
            fallbacks: Tally::default(),
            reasoner_calls: Tally::default(),
            reasoner_errors: Tally::default(),
            divisions: BTreeMap::new(),
            settled: 0,
            last_latency: None,
            max_latency: Duration::ZERO,
            max_handle: Duration::ZERO,
        }
    }

    /// An event arrived at `now`.
    pub fn on_event(&mut self, event: &Event, now: Instant) {
        let input = input_of(event);
        if let Some(seen) = self.inputs.iter_mut().find(|s| s.input == input) {
            seen.count += 1;
            seen.last = Some(now);
        }
        if let Event::Groups(g) = event {
            self.divisions.entry(g.division_id).or_insert(now);
        }
    }

    /// The logic handed back `out` at `now`, after `took` of handling.
    pub fn on_outputs(&mut self, out: &Outputs, took: Duration, now: Instant) {
        self.max_handle = self.max_handle.max(took);
        for incident in &out.incidents {
            match incident {
                Incident::Rejected => self.rejected.add(now),
                Incident::DeadlineMiss => self.misses.add(now),
            }
        }
        for e in &out.exchanges {
            self.reasoner_calls.add(now);
            if e.validation != msg::ReasonerExchange::VALIDATION_VALID {
                self.reasoner_errors.add(now);
            }
        }
        for r in &out.records {
            self.on_record(r, now);
        }
    }

    fn on_record(&mut self, r: &NegotiationRecord, now: Instant) {
        if r.fallback {
            self.fallbacks.add(now);
        }
        if !r.settled {
            return;
        }
        // Latency: from the division's arrival to the round that settled it. Older
        // divisions were superseded without settling here.
        if let Some(since) = self.divisions.get(&r.division_id).copied() {
            let latency = now.duration_since(since);
            self.last_latency = Some(latency);
            self.max_latency = self.max_latency.max(latency);
            self.settled += 1;
        }
        self.divisions = self.divisions.split_off(&r.division_id);
    }

    /// The node's statuses at `now`: `inputs` and `decisions`.
    pub fn report(&mut self, now: Instant) -> Vec<Status> {
        vec![self.inputs_status(now), self.decisions_status(now)]
    }

    fn inputs_status(&self, now: Instant) -> Status {
        let mut findings = Vec::new();
        let mut values = Vec::new();
        for seen in &self.inputs {
            let name = topic_name(seen.input);
            values.push((format!("{name} messages"), seen.count.to_string()));
            let Some(last) = seen.last else {
                values.push((format!("{name} age [s]"), "never".into()));
                if seen.input == Input::Map && now.duration_since(self.started) > MAP_WARN {
                    findings.push((
                        HealthLevel::Warn,
                        format!("no map after {} s", MAP_WARN.as_secs()),
                    ));
                }
                continue;
            };
            let age = now.duration_since(last);
            values.push((format!("{name} age [s]"), secs(age)));
            // The map and the orders come once per episode or division: their age says
            // nothing. The per-step streams must keep coming.
            if matches!(seen.input, Input::States | Input::Groups) {
                if age > INPUT_ERROR {
                    findings.push((
                        HealthLevel::Error,
                        format!("{name} silent for {:.1} s", age.as_secs_f64()),
                    ));
                } else if age > INPUT_WARN {
                    findings.push((
                        HealthLevel::Warn,
                        format!("{name} late by {:.1} s", age.as_secs_f64()),
                    ));
                }
            }
        }
        Status::assess("inputs", findings, "inputs current", values)
    }

    fn decisions_status(&mut self, now: Instant) -> Status {
        let mut findings = Vec::new();
        let rejected = self.rejected.recent(now);
        let misses = self.misses.recent(now);
        let fallbacks = self.fallbacks.recent(now);
        let calls = self.reasoner_calls.recent(now);
        let errors = self.reasoner_errors.recent(now);
        let window = WINDOW.as_secs();
        if misses >= ERROR_COUNT {
            findings.push((
                HealthLevel::Error,
                format!("{misses} deadlines missed in {window} s"),
            ));
        } else if misses > 0 {
            findings.push((
                HealthLevel::Warn,
                format!("{misses} deadline(s) missed in {window} s"),
            ));
        }
        if errors >= ERROR_COUNT && errors == calls {
            findings.push((
                HealthLevel::Error,
                format!("all {calls} reasoner calls of {window} s failed"),
            ));
        } else if errors > 0 {
            findings.push((
                HealthLevel::Warn,
                format!("{errors} of {calls} reasoner calls failed in {window} s"),
            ));
        }
        if rejected > 0 {
            findings.push((
                HealthLevel::Warn,
                format!("{rejected} message(s) rejected in {window} s"),
            ));
        }
        if fallbacks > 0 {
            findings.push((
                HealthLevel::Warn,
                format!("{fallbacks} fallback decision(s) in {window} s"),
            ));
        }
        let values = vec![
            ("rejected messages".into(), self.rejected.total.to_string()),
            ("deadline misses".into(), self.misses.total.to_string()),
            ("fallback rounds".into(), self.fallbacks.total.to_string()),
            (
                "reasoner calls".into(),
                self.reasoner_calls.total.to_string(),
            ),
            (
                "reasoner errors".into(),
                self.reasoner_errors.total.to_string(),
            ),
            ("divisions settled".into(), self.settled.to_string()),
            (
                "negotiation latency [s]".into(),
                self.last_latency.map_or_else(|| "none".into(), secs),
            ),
            ("max negotiation latency [s]".into(), secs(self.max_latency)),
            ("max handling time [s]".into(), secs(self.max_handle)),
        ];
        Status::assess("decisions", findings, "deciding normally", values)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn value<'a>(s: &'a Status, key: &str) -> &'a str {
        &s.values.iter().find(|(k, _)| k == key).expect(key).1
    }

    fn states() -> Event {
        Event::States(msg::VehicleStateArray::default())
    }

    #[test]
    fn a_streamed_input_is_warn_then_error_as_it_ages_and_ok_again_when_it_comes() {
        let t0 = Instant::now();
        let mut h = Health::new(&[Input::Map, Input::States], t0);
        let r = h.report(t0);
        assert_eq!(r[0].level, HealthLevel::Ok);
        assert_eq!(r[0].component, "inputs");
        assert_eq!(value(&r[0], "/v2x/vehicle_states age [s]"), "never");
        h.on_event(&Event::Map(msg::IntersectionMap::default()), t0);
        h.on_event(&states(), t0);
        assert_eq!(h.report(t0 + INPUT_WARN).remove(0).level, HealthLevel::Ok);
        let late = h.report(t0 + INPUT_WARN + Duration::from_millis(1));
        assert_eq!(late[0].level, HealthLevel::Warn);
        assert!(
            late[0].message.contains("/v2x/vehicle_states late"),
            "{}",
            late[0].message
        );
        let gone = h.report(t0 + INPUT_ERROR + Duration::from_millis(1));
        assert_eq!(gone[0].level, HealthLevel::Error);
        // The map, once per episode, never ages into a warning.
        h.on_event(&states(), t0 + INPUT_ERROR * 2);
        let r = h.report(t0 + INPUT_ERROR * 2);
        assert_eq!(r[0].level, HealthLevel::Ok);
        assert_eq!(value(&r[0], "/v2x/vehicle_states messages"), "2");
    }

    #[test]
    fn a_missing_map_is_a_warning_after_its_grace() {
        let t0 = Instant::now();
        let mut h = Health::new(&[Input::Map], t0);
        assert_eq!(h.report(t0 + MAP_WARN).remove(0).level, HealthLevel::Ok);
        let r = h.report(t0 + MAP_WARN + Duration::from_millis(1));
        assert_eq!(r[0].level, HealthLevel::Warn);
        assert!(r[0].message.contains("no map"));
    }

    #[test]
    fn incidents_raise_the_level_within_the_window_and_stay_counted_after() {
        let t0 = Instant::now();
        let mut h = Health::new(&[], t0);
        let mut out = Outputs::default();
        out.rejected("bad");
        out.missed("late");
        h.on_outputs(&out, Duration::from_millis(5), t0);
        let d = h.report(t0).remove(1);
        assert_eq!(d.level, HealthLevel::Warn);
        assert!(d.message.contains("1 deadline(s) missed"), "{}", d.message);
        assert_eq!(value(&d, "rejected messages"), "1");
        let mut more = Outputs::default();
        more.missed("late");
        more.missed("late");
        h.on_outputs(&more, Duration::ZERO, t0 + Duration::from_secs(1));
        let d = h.report(t0 + Duration::from_secs(1)).remove(1);
        assert_eq!(d.level, HealthLevel::Error);
        assert_eq!(d.message, "3 deadlines missed in 10 s");
        let later = h.report(t0 + WINDOW * 2).remove(1);
        assert_eq!(later.level, HealthLevel::Ok);
        assert_eq!(later.message, "deciding normally");
        assert_eq!(value(&later, "deadline misses"), "3");
        assert_eq!(value(&later, "max handling time [s]"), "0.005");
    }

    #[test]
    fn reasoner_failures_are_error_only_when_no_call_worked() {
        let t0 = Instant::now();
        let call = |validation| msg::ReasonerExchange {
            validation,
            ..Default::default()
        };
        let mut h = Health::new(&[], t0);
        let mut out = Outputs {
            exchanges: vec![call(msg::ReasonerExchange::VALIDATION_FAILED); 3],
            ..Outputs::default()
        };
        h.on_outputs(&out, Duration::ZERO, t0);
        assert_eq!(h.report(t0).remove(1).level, HealthLevel::Error);
        out.exchanges = vec![call(msg::ReasonerExchange::VALIDATION_VALID)];
        h.on_outputs(&out, Duration::ZERO, t0);
        let d = h.report(t0).remove(1);
        assert_eq!(d.level, HealthLevel::Warn);
        assert!(d.message.contains("3 of 4 reasoner calls"), "{}", d.message);
    }

    #[test]
    fn negotiation_latency_runs_from_the_division_to_its_settled_record() {
        let t0 = Instant::now();
        let mut h = Health::new(&[Input::Groups], t0);
        let groups = |division_id| {
            Event::Groups(msg::GroupAssignment {
                division_id,
                ..Default::default()
            })
        };
        let record = |division_id, settled, fallback| msg::NegotiationRecord {
            division_id,
            settled,
            fallback,
            ..Default::default()
        };
        h.on_event(&groups(1), t0);
        // The same division again keeps its first arrival.
        h.on_event(&groups(1), t0 + Duration::from_millis(100));
        let mut out = Outputs {
            records: vec![record(1, false, false)],
            ..Outputs::default()
        };
        h.on_outputs(&out, Duration::ZERO, t0 + Duration::from_millis(200));
        out.records = vec![record(1, true, true)];
        h.on_outputs(&out, Duration::ZERO, t0 + Duration::from_millis(300));
        let d = h.report(t0 + Duration::from_millis(300)).remove(1);
        assert_eq!(value(&d, "negotiation latency [s]"), "0.300");
        assert_eq!(value(&d, "divisions settled"), "1");
        assert_eq!(d.level, HealthLevel::Warn);
        assert!(d.message.contains("1 fallback"), "{}", d.message);
        // A record of a division never seen is not a latency.
        out.records = vec![record(9, true, false)];
        h.on_outputs(&out, Duration::ZERO, t0 + Duration::from_secs(1));
        let d = h.report(t0 + Duration::from_secs(1)).remove(1);
        assert_eq!(value(&d, "divisions settled"), "1");
        assert_eq!(value(&d, "max negotiation latency [s]"), "0.300");
    }
}
