//! The four logics wired together in one process (a message bus instead of DDS),
//! closed over a point-mass simulation of the built-in intersection.

use std::collections::VecDeque;
use std::sync::Arc;
use std::time::{Duration, Instant};

use v2x_core::grouping::{divide_groups, GroupingOptions};
use v2x_core::kinematics::step as integrate;
use v2x_core::map::{Entry, Intersection, Turn};
use v2x_core::metrics::footprints_overlap;
use v2x_core::modes::{decide, DecisionOptions, Mode};
use v2x_core::negotiation::{block_on, RuleReasoner};
use v2x_msgs::msg;

use crate::agent::{AgentOptions, VehicleAgent};
use crate::convert::{exchange_from_msg, exchange_msg};
use crate::divider::{DividerOptions, GroupDivider};
use crate::io::{Event, Logic};
use crate::planner::{ActionPlanner, PlannerNodeOptions};
use crate::reasoner::NodeReasoner;
use crate::rsu::{Rsu, RsuOptions};
use crate::testing::{map_msg, states_msg, Car};
use crate::world::World;
use crate::Outputs;
use v2x_llm::prompts::Prompts;
use v2x_llm::{
    ChatBackend, ChatReply, ChatRequest, Decision, Exchange, FinishReason, Grammar, LlmReasoner,
    LlmResult, ReasonerOptions, Usage, Validation,
};

struct Graph {
    divider: GroupDivider,
    agents: Vec<VehicleAgent>,
    rsu: Rsu,
    planner: ActionPlanner,
    records: Vec<msg::NegotiationRecord>,
    exchanges: Vec<msg::ReasonerExchange>,
    pass_orders: Vec<msg::PassOrder>,
    groups: Vec<msg::GroupAssignment>,
    warnings: Vec<String>,
}

enum Msg {
    Groups(msg::GroupAssignment),
    Viewpoint(msg::PassOrderViewpoint),
    Local(msg::PassOrder),
    Global(msg::PassOrder),
}

impl Graph {
    fn new(mode: Mode, ids: &[String]) -> Self {
        let reasoner = Arc::new(RuleReasoner::with_planner(
            DecisionOptions::default().planner,
        ));
        Self::with_reasoner(mode, ids, reasoner.into())
    }

    fn with_reasoner(mode: Mode, ids: &[String], reasoner: NodeReasoner) -> Self {
        let decision = DecisionOptions::default();
        let agent_opts = AgentOptions {
            mode,
            decision,
            ..AgentOptions::default()
        };
        Self {
            divider: GroupDivider::new(DividerOptions::default()),
            agents: ids
                .iter()
                .map(|id| VehicleAgent::new(id.clone(), agent_opts, reasoner.clone()))
                .collect(),
            rsu: Rsu::new(
                RsuOptions {
                    mode,
                    decision,
                    ..RsuOptions::default()
                },
                reasoner,
            ),
            planner: ActionPlanner::new(PlannerNodeOptions {
                mode,
                decision,
                ..PlannerNodeOptions::default()
            }),
            exchanges: Vec::new(),
            records: Vec::new(),
            pass_orders: Vec::new(),
            groups: Vec::new(),
            warnings: Vec::new(),
        }
    }

    /// Routes `out` (and everything it leads to) to the subscribers; returns commands.
    fn deliver(&mut self, out: Outputs, now: Instant) -> Vec<msg::AccelerationCommandArray> {
        let mut queue = VecDeque::new();
        let mut commands = Vec::new();
        let mut take = |out: Outputs, queue: &mut VecDeque<Msg>, g: &mut Self| {
            g.warnings
                .extend(out.warnings().into_iter().map(String::from));
            g.records.extend(out.records);
            g.exchanges.extend(out.exchanges);
            commands.extend(out.commands);
            queue.extend(out.groups.into_iter().map(Msg::Groups));
            queue.extend(out.viewpoints.into_iter().map(Msg::Viewpoint));
            queue.extend(out.local_orders.into_iter().map(Msg::Local));
            queue.extend(out.pass_orders.into_iter().map(Msg::Global));
        };
        take(out, &mut queue, self);
        while let Some(m) = queue.pop_front() {
            let mut outs = Vec::new();
            match &m {
                Msg::Groups(g) => {
                    self.groups.push(g.clone());
                    for a in &mut self.agents {
                        outs.push(block_on(a.handle(Event::Groups(g.clone()), now)));
                    }
                    outs.push(block_on(self.rsu.handle(Event::Groups(g.clone()), now)));
                    outs.push(self.planner.on_groups(g, now));
                }
                Msg::Viewpoint(v) => {
                    for a in &mut self.agents {
                        outs.push(block_on(a.on_viewpoint(v, now)));
                    }
                }
                Msg::Local(o) => {
                    outs.push(block_on(self.rsu.on_local_order(o, now)));
                    outs.push(self.planner.on_local_order(o, now));
                }
                Msg::Global(o) => {
                    self.pass_orders.push(o.clone());
                    outs.push(self.planner.on_pass_order(o, now));
                }
            }
            for o in outs {
                take(o, &mut queue, self);
            }
        }
        commands
    }

    /// Every node's timeout check at `now`.
    fn tick(&mut self, now: Instant) -> Vec<msg::AccelerationCommandArray> {
        let mut out = Outputs::default();
        for a in &mut self.agents {
            out.extend(block_on(a.on_tick(now)));
        }
        out.extend(block_on(self.rsu.on_tick(now)));
        out.extend(self.planner.on_tick(now));
        self.deliver(out, now)
    }

    /// The map, then the states: what the bridge sends.
    fn map(
        &mut self,
        m: &msg::IntersectionMap,
        now: Instant,
    ) -> Vec<msg::AccelerationCommandArray> {
        let mut out = self.divider.on_map(m);
        for a in &mut self.agents {
            out.extend(block_on(a.handle(Event::Map(m.clone()), now)));
        }
        out.extend(block_on(self.rsu.handle(Event::Map(m.clone()), now)));
        out.extend(self.planner.on_map(m, now));
        self.deliver(out, now)
    }

    /// States to every node, the divider last (as over DDS, the division of a step may
    /// come before or after its states; the others must cope either way).
    fn states(
        &mut self,
        m: &msg::VehicleStateArray,
        now: Instant,
    ) -> Vec<msg::AccelerationCommandArray> {
        let mut out = Outputs::default();
        for a in &mut self.agents {
            out.extend(block_on(a.handle(Event::States(m.clone()), now)));
        }
        out.extend(block_on(self.rsu.handle(Event::States(m.clone()), now)));
        out.extend(self.planner.on_states(m, now));
        out.extend(self.divider.on_states(m));
        self.deliver(out, now)
    }
}

fn spawn_cars() -> Vec<Car> {
    vec![
        Car::new("cav0", 0, "straight", 45.0),
        Car::new("cav1", 1, "left", 40.0),
        Car::new("cav2", 2, "straight", 35.0),
        Car::new("cav3", 3, "left", 42.0),
        Car::new("cav4", 0, "left", 30.0),
    ]
}

struct Run {
    commands: Vec<msg::AccelerationCommandArray>,
    graph: Graph,
    overlaps: usize,
    cleared: usize,
    steps: u32,
    /// Wall time the simulation waited for commands (node timeouts).
    waited: Duration,
}

/// Runs `mode` closed loop until every car is 30 m past the box (or 60 s).
fn run(mode: Mode, cars: Vec<Car>) -> Run {
    let ids: Vec<String> = cars.iter().map(|c| c.id.clone()).collect();
    run_graph(Graph::new(mode, &ids), cars)
}

fn run_graph(mut g: Graph, mut cars: Vec<Car>) -> Run {
    let map = Intersection::default();
    // Wall time: it passes only while the lock-step simulation waits for commands.
    let start = Instant::now();
    let mut wall = start;
    assert!(g.map(&map_msg(), wall).is_empty());
    let route = |c: &Car| {
        let turn = match c.turn.as_str() {
            "left" => Turn::Left,
            "right" => Turn::Right,
            _ => Turn::Straight,
        };
        map.route(Entry::new(c.entry).unwrap(), turn)
    };
    let mut all = Vec::new();
    let (mut overlaps, mut cleared) = (0, 0);
    let mut step = 0;
    while !cars.is_empty() && step < 600 {
        let states = states_msg(step, &cars);
        let mut cmds = g.states(&states, wall);
        let waited_since = wall;
        while cmds.is_empty() && wall - waited_since < Duration::from_secs(30) {
            wall += Duration::from_millis(250);
            cmds = g.tick(wall);
        }
        assert_eq!(cmds.len(), 1, "step {step}: one command array");
        let c = &cmds[0];
        assert_eq!(c.step, step);
        let mut got: Vec<&str> = c.commands.iter().map(|c| c.vehicle_id.as_str()).collect();
        got.sort();
        let want: Vec<&str> = cars.iter().map(|c| c.id.as_str()).collect();
        assert_eq!(
            got, want,
            "step {step}: a command for every vehicle and no other"
        );
        for car in &mut cars {
            let a = c
                .commands
                .iter()
                .find(|x| x.vehicle_id == car.id)
                .unwrap()
                .acceleration;
            (car.s, car.speed) = integrate(car.s, car.speed, a, 0.1, 10.0);
        }
        for (i, a) in cars.iter().enumerate() {
            for b in &cars[i + 1..] {
                let (ra, rb) = (route(a), route(b));
                let (pa, pb) = (ra.path.point_at(a.s), rb.path.point_at(b.s));
                if footprints_overlap(
                    [pa.x, pa.y],
                    ra.path.heading_at(a.s),
                    [pb.x, pb.y],
                    rb.path.heading_at(b.s),
                    5.0,
                    2.0,
                ) {
                    overlaps += 1;
                }
            }
        }
        let before = cars.len();
        cars.retain(|c| c.s < route(c).box_exit.unwrap() + 30.0);
        cleared += before - cars.len();
        all.extend(cmds);
        step += 1;
    }
    Run {
        commands: all,
        graph: g,
        overlaps,
        cleared,
        steps: step,
        waited: wall - start,
    }
}

#[test]
fn iign_graph_clears_every_vehicle_safely_and_deterministically() {
    let r = run(Mode::Iign, spawn_cars());
    assert_eq!(r.cleared, 5, "after {} steps", r.steps);
    assert_eq!(r.overlaps, 0);
    assert!(r.graph.warnings.is_empty(), "{:?}", r.graph.warnings);
    // Every division got a global order naming each of its vehicles once, and the
    // divisions only ever grew in id.
    for d in r.graph.groups.windows(2) {
        assert!(d[0].division_id <= d[1].division_id);
    }
    let last_division = r.graph.groups.last().unwrap().division_id;
    assert_eq!(r.graph.pass_orders.len() as u32, last_division);
    for o in &r.graph.pass_orders {
        let g = r
            .graph
            .groups
            .iter()
            .find(|g| g.division_id == o.division_id)
            .unwrap();
        let mut members: Vec<&str> = g
            .groups
            .iter()
            .flat_map(|g| g.vehicle_ids.iter().map(String::as_str))
            .collect();
        let mut ordered: Vec<&str> = o.entries.iter().map(|e| e.vehicle_id.as_str()).collect();
        members.sort();
        ordered.sort();
        assert_eq!(members, ordered);
        assert_eq!(o.source, msg::PassOrder::SOURCE_INTER_GROUP);
    }
    assert!(r
        .graph
        .records
        .iter()
        .any(|rec| rec.level == msg::NegotiationRecord::LEVEL_INTRA_GROUP && rec.settled));
    let again = run(Mode::Iign, spawn_cars());
    // Debug output, so that NaN target times compare equal.
    assert_eq!(
        format!("{:?}", again.commands),
        format!("{:?}", r.commands),
        "same input, same commands"
    );
}

#[test]
fn the_graph_decides_as_the_core_does() {
    // Step 0: every vehicle is active, so the graph's commands must be exactly the
    // accelerations of `modes::decide` on the same situation and groups.
    let cars = spawn_cars();
    let decision = DecisionOptions::default();
    let mut world = World::default();
    world.set_map(&map_msg()).unwrap();
    let frame = world.ingest(&states_msg(0, &cars)).unwrap();
    let groups = divide_groups(&frame.states_of(&frame.active), &GroupingOptions::default())
        .unwrap()
        .groups;
    let reasoner = RuleReasoner::with_planner(decision.planner);
    for mode in Mode::ALL {
        let d = block_on(decide(
            mode,
            &reasoner,
            &frame.situation,
            &groups,
            &decision,
        ))
        .unwrap();
        let ids: Vec<String> = cars.iter().map(|c| c.id.clone()).collect();
        let mut g = Graph::new(mode, &ids);
        g.map(&map_msg(), Instant::now());
        let cmds = g.states(&states_msg(0, &cars), Instant::now());
        for c in &cmds[0].commands {
            assert_eq!(
                Some(c.acceleration),
                d.accel(&c.vehicle_id),
                "{mode} {}",
                c.vehicle_id
            );
        }
        if mode == Mode::Iign {
            let global: Vec<&str> = d
                .global
                .as_ref()
                .unwrap()
                .order
                .iter()
                .map(|e| e.id.as_str())
                .collect();
            let published: Vec<&str> = g.pass_orders[0]
                .entries
                .iter()
                .map(|e| e.vehicle_id.as_str())
                .collect();
            assert_eq!(published, global);
            let rounds: u32 = d.stats.total_rounds;
            assert_eq!(g.records.len() as u32, rounds);
        }
    }
}

#[test]
fn every_mode_answers_every_step() {
    for mode in [Mode::Ivd, Mode::Ign, Mode::Fcfs, Mode::Optimal] {
        let r = run(mode, spawn_cars());
        assert_eq!(r.cleared, 5, "{mode}");
        assert!(
            r.graph.warnings.is_empty(),
            "{mode}: {:?}",
            r.graph.warnings
        );
        // IVD and IGN are blind to some conflicts (other vehicles' beliefs, other
        // groups): collisions are possible there, by design of the comparison.
        if mode.global_order() {
            assert_eq!(r.overlaps, 0, "{mode}");
        }
    }
}

#[test]
fn bad_input_is_reported_and_ignored() {
    let cars = spawn_cars();
    let ids: Vec<String> = cars.iter().map(|c| c.id.clone()).collect();
    let mut g = Graph::new(Mode::Iign, &ids);
    let now = Instant::now();
    g.map(&map_msg(), now);
    assert_eq!(g.states(&states_msg(0, &cars), now).len(), 1);
    // NaN, duplicate ids, empty: no commands, a warning (or a note for the empty one).
    let mut nan = states_msg(1, &cars);
    nan.vehicles[2].x = f64::NAN;
    let mut dup = states_msg(1, &cars);
    dup.vehicles[1].id = dup.vehicles[0].id.clone();
    for bad in [nan, dup] {
        let mut out = g.planner.on_states(&bad, now);
        out.extend(g.divider.on_states(&bad));
        assert!(out.commands.is_empty() && out.groups.is_empty());
        assert_eq!(out.warnings().len(), 2, "{:?}", out.log);
    }
    let out = g.planner.on_states(&states_msg(1, &[]), now);
    assert!(out.commands.is_empty());
    assert!(out.log.iter().any(|(_, l)| l.contains("no vehicle")));
    // A viewpoint from a vehicle outside the group: every agent says so, none uses it.
    let division = g.groups.last().unwrap().clone();
    let ghost = msg::PassOrderViewpoint {
        vehicle_id: "ghost".into(),
        division_id: division.division_id,
        group_id: 0,
        round: 1,
        ..Default::default()
    };
    let out = block_on(g.agents[0].on_viewpoint(&ghost, now));
    assert!(
        out.warnings().iter().any(|w| w.contains("ghost")),
        "{:?}",
        out.log
    );
    assert!(out.local_orders.is_empty() && out.records.is_empty());
    // The next step still works, and a global order naming a vehicle that does not
    // exist is refused; after the timeout the planner falls back, commanding only the
    // vehicles that drive.
    let step1 = g.states(&states_msg(1, &cars), now);
    assert_eq!(step1.len(), 1);
    let mut bogus = g.pass_orders[0].clone();
    bogus.division_id += 1;
    bogus.entries.push(msg::PassOrderEntry {
        vehicle_id: "ghost".into(),
        group_id: 0,
    });
    let next = msg::GroupAssignment {
        division_id: bogus.division_id,
        step: 2,
        ..division.clone()
    };
    let mut out = g.planner.on_pass_order(&bogus, now);
    out.extend(g.planner.on_groups(&next, now));
    out.extend(g.planner.on_states(&states_msg(2, &cars), now));
    assert!(out.commands.is_empty());
    assert!(
        out.warnings().iter().any(|w| w.contains("ghost")),
        "{:?}",
        out.log
    );
    let later = now + Duration::from_secs(10);
    let out = g.planner.on_tick(later);
    assert_eq!(out.commands.len(), 1);
    let cmd_ids: Vec<&str> = out.commands[0]
        .commands
        .iter()
        .map(|c| c.vehicle_id.as_str())
        .collect();
    assert_eq!(cmd_ids, ids.iter().map(String::as_str).collect::<Vec<_>>());
    assert!(out.warnings().iter().any(|w| w.contains("previous orders")));
}

/// A model that answers every request with `reply(schema)`.
struct Scripted(fn(&serde_json::Value) -> String);

#[async_trait::async_trait]
impl ChatBackend for Scripted {
    fn model(&self) -> &str {
        "scripted"
    }

    async fn chat(&self, request: &ChatRequest) -> LlmResult<ChatReply> {
        let schema = request
            .json_schema
            .as_ref()
            .expect("every decision sends a schema");
        Ok(ChatReply {
            content: (self.0)(schema),
            usage: Usage {
                prompt_tokens: 10,
                completion_tokens: 5,
            },
            latency: Duration::from_millis(1),
            model: "scripted".into(),
            finish_reason: FinishReason::Stop,
        })
    }
}

/// The shortest reply the schema allows: valid, but with no judgement at all.
fn shortest_valid(schema: &serde_json::Value) -> String {
    let grammar = Grammar::from_schema(schema).unwrap();
    String::from_utf8(grammar.matcher().completion().unwrap()).unwrap()
}

fn llm_run(backend: Scripted) -> Run {
    let runtime = tokio::runtime::Runtime::new().unwrap();
    let _context = runtime.enter();
    let llm = LlmReasoner::new(
        Arc::new(backend),
        Prompts::builtin().unwrap(),
        ReasonerOptions::default(),
    );
    let cars = spawn_cars();
    let ids: Vec<String> = cars.iter().map(|c| c.id.clone()).collect();
    run_graph(Graph::with_reasoner(Mode::Iign, &ids, llm.into()), cars)
}

#[test]
fn an_llm_that_answers_garbage_changes_nothing_about_safety() {
    let r = llm_run(Scripted(|_| "<html>502</html>".to_owned()));
    assert_eq!(r.cleared, 5, "after {} steps", r.steps);
    assert_eq!(r.overlaps, 0);
    // Failed viewpoints are published as abstentions: nobody waits for a timeout.
    assert_eq!(r.waited, Duration::ZERO);
    assert!(
        r.graph.warnings.iter().all(|w| !w.contains("within")),
        "{:?}",
        r.graph.warnings
    );
    assert!(!r.graph.exchanges.is_empty());
    for m in &r.graph.exchanges {
        let e = exchange_from_msg(m).unwrap();
        assert!(matches!(e.validation, Validation::Invalid { .. }), "{e:?}");
        assert_eq!(e.reply.as_deref(), Some("<html>502</html>"));
        assert!(m.node == "rsu" || m.node.starts_with("cav"), "{}", m.node);
        assert!(m.division_id >= 1);
    }
    // Every negotiation that needed the reasoner was settled by the fallback.
    let settled: Vec<_> = r.graph.records.iter().filter(|x| x.settled).collect();
    assert!(settled.iter().any(|x| x.fallback));
    assert!(settled.iter().all(|x| x.fallback || x.request.is_empty()));
}

#[test]
fn an_llm_that_answers_validly_is_published_and_planned_safely() {
    let r = llm_run(Scripted(shortest_valid));
    assert_eq!(r.cleared, 5, "after {} steps", r.steps);
    assert_eq!(r.overlaps, 0);
    let exchanges: Vec<Exchange> = r
        .graph
        .exchanges
        .iter()
        .map(|m| exchange_from_msg(m).unwrap())
        .collect();
    assert!(exchanges.iter().any(|e| e.validation == Validation::Valid));
    for decision in [
        Decision::Viewpoint,
        Decision::Classify,
        Decision::Resolve,
        Decision::GlobalOrder,
    ] {
        assert!(
            exchanges.iter().any(|e| e.decision == decision),
            "no {decision:?} exchange"
        );
    }
    for (m, e) in r.graph.exchanges.iter().zip(&exchanges) {
        assert_eq!(
            exchange_msg(m.header.stamp.clone(), &m.node, m.division_id, e),
            *m
        );
    }
}

#[test]
fn a_dead_agent_costs_one_timeout_per_division_not_per_step() {
    let cars = spawn_cars();
    let ids: Vec<String> = cars.iter().map(|c| c.id.clone()).collect();
    let mut g = Graph::new(Mode::Ivd, &ids);
    g.agents.retain(|a| a.id() != "cav2"); // its process never came up
    let r = run_graph(g, cars);
    assert!(r.steps > 50);
    let divisions: std::collections::BTreeSet<u32> =
        r.graph.groups.iter().map(|d| d.division_id).collect();
    let timeouts = r
        .graph
        .warnings
        .iter()
        .filter(|w| w.contains("are incomplete"))
        .count();
    assert!(
        timeouts >= 1 && timeouts <= divisions.len(),
        "{timeouts} timeouts, {} divisions",
        divisions.len()
    );
    let order_timeout = PlannerNodeOptions::default().order_timeout;
    assert!(
        r.waited <= order_timeout * divisions.len() as u32 + Duration::from_secs(1),
        "waited {:?}",
        r.waited
    );
}
