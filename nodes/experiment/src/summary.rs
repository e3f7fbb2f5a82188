//! Aggregation of episodes into the paper's tables: per method and vehicle count, and
//! negotiation rounds by group size (Table II).

use std::collections::BTreeMap;
use std::fmt::Write;

use serde::Serialize;

use crate::grid::Method;
use crate::record::{EpisodeRecord, LlmUse};
use crate::timing::TimingCell;

/// Mean, minimum, maximum and count of a sample.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Stat {
    /// Values in the sample.
    pub count: usize,
    /// Their mean.
    pub mean: f64,
    /// The least.
    pub min: f64,
    /// The greatest.
    pub max: f64,
}

impl Stat {
    /// The statistics of `values`; `None` for an empty sample.
    pub fn of(values: impl IntoIterator<Item = f64>) -> Option<Self> {
        let mut it = values.into_iter();
        let first = it.next()?;
        let (mut count, mut sum, mut min, mut max) = (1usize, first, first, first);
        for v in it {
            count += 1;
            sum += v;
            min = min.min(v);
            max = max.max(v);
        }
        Some(Self {
            count,
            mean: sum / count as f64,
            min,
            max,
        })
    }
}

/// Distribution of PETs over every conflicting pair of the completed episodes.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct PetStat {
    /// PET values (pair and zone) in the distribution.
    pub pairs: usize,
    /// The least PET (s).
    pub min: f64,
    /// 5th percentile (s), nearest rank: the near-misses without the single worst.
    pub p5: f64,
    /// Median (s).
    pub median: f64,
    /// Mean (s).
    pub mean: f64,
}

impl PetStat {
    fn of(mut pets: Vec<f64>) -> Option<Self> {
        if pets.is_empty() {
            return None;
        }
        pets.sort_by(f64::total_cmp);
        let quantile = |q: f64| pets[((pets.len() - 1) as f64 * q).round() as usize];
        Some(Self {
            pairs: pets.len(),
            min: pets[0],
            p5: quantile(0.05),
            median: quantile(0.5),
            mean: pets.iter().sum::<f64>() / pets.len() as f64,
        })
    }
}

/// One method at one vehicle count.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Cell {
    /// The method.
    pub method: Method,
    /// Vehicles per episode.
    pub vehicles: usize,
    /// Episodes of the cell, failed ones included.
    pub episodes: usize,
    /// Episodes that did not run to their end.
    pub failed: usize,
    /// Completed episodes with a collision.
    pub collisions: usize,
    /// Collisions among the completed episodes; `None` if none completed.
    pub collision_rate: Option<f64>,
    /// Completed without collision, over all episodes (failed ones count as unsafe).
    pub safe_passage_rate: f64,
    /// PETs of every pair of the completed episodes.
    pub pet: Option<PetStat>,
    /// Per-episode minimum PET.
    pub min_pet: Option<Stat>,
    /// Per-episode mean speed (m/s).
    pub mean_speed: Option<Stat>,
    /// Per-episode mean delay (s).
    pub mean_delay: Option<Stat>,
    /// Fallback orders over the completed episodes.
    pub fallbacks: u32,
    /// Reasoner calls per completed episode.
    pub reasoner_calls: Option<Stat>,
    /// LLM reasoners: model calls, tokens and latency.
    pub llm: Option<LlmCell>,
    /// Deadlines and fail-safe of the completed episodes.
    pub timing: Option<TimingCell>,
    /// Wall seconds per episode, failed ones included.
    pub wall_s: Option<Stat>,
    /// Why episodes failed, as `seed N: reason`.
    pub failures: Vec<String>,
    /// Episodes that failed to run and were run again, with the reasons.
    pub retries: Vec<String>,
}

/// What an LLM reasoner did over the completed episodes of a cell.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct LlmCell {
    /// Model calls.
    pub calls: u32,
    /// Share of calls with a usable reply.
    pub valid_rate: Option<f64>,
    /// Calls whose reply could not be used.
    pub invalid: u32,
    /// Calls with no reply.
    pub failed: u32,
    /// Tokens per episode.
    pub prompt_tokens: Option<Stat>,
    /// Generated tokens per episode.
    pub completion_tokens: Option<Stat>,
    /// Mean seconds per call, over all calls.
    pub latency_mean_s: Option<f64>,
    /// Seconds of the slowest call.
    pub latency_max_s: Option<f64>,
}

impl LlmCell {
    fn of(episodes: &[&EpisodeRecord]) -> Option<Self> {
        let uses: Vec<&LlmUse> = episodes.iter().filter_map(|e| e.llm.as_ref()).collect();
        if uses.is_empty() {
            return None;
        }
        let calls: u32 = uses.iter().map(|u| u.calls).sum();
        let valid: u32 = uses.iter().map(|u| u.valid).sum();
        let latency_sum: f64 = uses
            .iter()
            .filter_map(|u| u.latency_mean_s.map(|m| m * f64::from(u.calls)))
            .sum();
        Some(Self {
            calls,
            valid_rate: (calls > 0).then(|| f64::from(valid) / f64::from(calls)),
            invalid: uses.iter().map(|u| u.invalid).sum(),
            failed: uses.iter().map(|u| u.failed).sum(),
            prompt_tokens: Stat::of(uses.iter().map(|u| u.prompt_tokens as f64)),
            completion_tokens: Stat::of(uses.iter().map(|u| u.completion_tokens as f64)),
            latency_mean_s: (calls > 0).then(|| latency_sum / f64::from(calls)),
            latency_max_s: uses.iter().filter_map(|u| u.latency_max_s).reduce(f64::max),
        })
    }
}

/// Negotiation rounds of one method for one group size (a row of Table II).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RoundsRow {
    /// The method.
    pub method: Method,
    /// `intra` (V2V) or `inter` (V2I).
    pub level: String,
    /// Vehicles in the negotiating group.
    pub group_size: usize,
    /// Rounds per negotiation of that size.
    pub rounds: Stat,
}

/// Everything `summary.json` holds.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Summary {
    /// One per method and vehicle count (Table II, Fig. 4).
    pub cells: Vec<Cell>,
    /// Rounds by method, level and group size (Fig. 5).
    pub rounds: Vec<RoundsRow>,
}

/// Aggregates the episodes; cells and rows follow the order of `methods`, then counts.
pub fn summarize(methods: &[Method], episodes: &[EpisodeRecord]) -> Summary {
    let mut cells = Vec::new();
    let mut rounds = Vec::new();
    for &method in methods {
        let of_method: Vec<&EpisodeRecord> = episodes
            .iter()
            .filter(|e| e.method == method.name())
            .collect();
        let mut counts: Vec<usize> = of_method.iter().map(|e| e.vehicles).collect();
        counts.sort();
        counts.dedup();
        for n in counts {
            let eps: Vec<&EpisodeRecord> = of_method
                .iter()
                .copied()
                .filter(|e| e.vehicles == n)
                .collect();
            cells.push(cell(method, n, &eps));
        }
        let mut by_size: BTreeMap<(String, usize), Vec<f64>> = BTreeMap::new();
        for e in of_method.iter().filter(|e| e.failure.is_none()) {
            for g in &e.rounds {
                by_size
                    .entry((g.level.clone(), g.size))
                    .or_default()
                    .push(f64::from(g.rounds));
            }
        }
        for ((level, group_size), values) in by_size {
            let rounds_stat = Stat::of(values).expect("non-empty by construction");
            rounds.push(RoundsRow {
                method,
                level,
                group_size,
                rounds: rounds_stat,
            });
        }
    }
    Summary { cells, rounds }
}

fn cell(method: Method, vehicles: usize, eps: &[&EpisodeRecord]) -> Cell {
    let done: Vec<&EpisodeRecord> = eps
        .iter()
        .copied()
        .filter(|e| e.failure.is_none())
        .collect();
    let collisions = done.iter().filter(|e| e.collision).count();
    Cell {
        method,
        vehicles,
        episodes: eps.len(),
        failed: eps.len() - done.len(),
        collisions,
        collision_rate: (!done.is_empty()).then(|| collisions as f64 / done.len() as f64),
        safe_passage_rate: eps.iter().filter(|e| e.safe()).count() as f64 / eps.len().max(1) as f64,
        pet: PetStat::of(
            done.iter()
                .flat_map(|e| e.pets.iter().map(|p| p.pet))
                .collect(),
        ),
        min_pet: Stat::of(done.iter().filter_map(|e| e.min_pet)),
        mean_speed: Stat::of(done.iter().filter_map(|e| e.mean_speed)),
        mean_delay: Stat::of(done.iter().filter_map(|e| e.mean_delay)),
        fallbacks: done.iter().map(|e| e.fallbacks).sum(),
        reasoner_calls: Stat::of(done.iter().map(|e| f64::from(e.reasoner_calls))),
        llm: LlmCell::of(&done),
        timing: TimingCell::of(
            done.iter()
                .filter_map(|e| e.timing.as_ref().map(|t| (e.steps, t))),
        ),
        wall_s: Stat::of(eps.iter().map(|e| e.wall_s)),
        failures: eps
            .iter()
            .filter_map(|e| e.failure.as_ref().map(|f| format!("seed {}: {f}", e.seed)))
            .collect(),
        retries: eps
            .iter()
            .flat_map(|e| {
                e.earlier_failures
                    .iter()
                    .map(move |f| format!("seed {}: {f}", e.seed))
            })
            .collect(),
    }
}

/// A markdown table: the header row, its rule, then one row per item of `rows`.
fn table(md: &mut String, header: &[&str], rows: impl Iterator<Item = Vec<String>>) {
    let _ = writeln!(md, "| {} |", header.join(" | "));
    let _ = writeln!(md, "|{}", "---|".repeat(header.len()));
    for row in rows {
        let _ = writeln!(md, "| {} |", row.join(" | "));
    }
}

fn pct(v: Option<f64>) -> String {
    v.map_or_else(|| "-".to_owned(), |r| format!("{:.0}%", 100.0 * r))
}

fn opt(v: Option<f64>, digits: usize) -> String {
    v.map_or_else(|| "-".to_owned(), |x| format!("{x:.digits$}"))
}

impl Summary {
    /// `summary.md`: the safety/efficiency table and Table II.
    pub fn markdown(&self) -> String {
        let mut md = String::new();
        md.push_str("## Safety and efficiency (Fig. 4)\n\n");
        table(
            &mut md,
            &[
                "method",
                "vehicles",
                "episodes",
                "failed",
                "safe passage",
                "collision rate",
                "min PET (s)",
                "PET p5 / median (s)",
                "mean speed (m/s)",
                "mean delay (s)",
                "fallbacks",
            ],
            self.cells.iter().map(|c| {
                vec![
                    c.method.label().to_owned(),
                    c.vehicles.to_string(),
                    c.episodes.to_string(),
                    c.failed.to_string(),
                    format!("{:.0}%", 100.0 * c.safe_passage_rate),
                    pct(c.collision_rate),
                    opt(c.pet.map(|p| p.min), 2),
                    format!(
                        "{} / {}",
                        opt(c.pet.map(|p| p.p5), 2),
                        opt(c.pet.map(|p| p.median), 2)
                    ),
                    opt(c.mean_speed.map(|s| s.mean), 2),
                    opt(c.mean_delay.map(|s| s.mean), 2),
                    c.fallbacks.to_string(),
                ]
            }),
        );
        md.push_str("\n## Negotiation rounds by group size (Table II)\n\n");
        table(
            &mut md,
            &[
                "method",
                "level",
                "group size",
                "groups",
                "mean",
                "min",
                "max",
            ],
            self.rounds.iter().map(|r| {
                vec![
                    r.method.label().to_owned(),
                    r.level.to_string(),
                    r.group_size.to_string(),
                    r.rounds.count.to_string(),
                    format!("{:.1}", r.rounds.mean),
                    r.rounds.min.to_string(),
                    r.rounds.max.to_string(),
                ]
            }),
        );
        if self.cells.iter().any(|c| c.llm.is_some()) {
            md.push_str("\n## LLM reasoner\n\n");
            table(
                &mut md,
                &[
                    "method",
                    "vehicles",
                    "calls",
                    "valid",
                    "invalid",
                    "failed",
                    "prompt tokens / episode",
                    "completion tokens / episode",
                    "latency mean / max (s)",
                ],
                self.cells.iter().filter_map(|c| {
                    let l = c.llm.as_ref()?;
                    Some(vec![
                        c.method.label().to_owned(),
                        c.vehicles.to_string(),
                        l.calls.to_string(),
                        pct(l.valid_rate),
                        l.invalid.to_string(),
                        l.failed.to_string(),
                        opt(l.prompt_tokens.map(|s| s.mean), 0),
                        opt(l.completion_tokens.map(|s| s.mean), 0),
                        format!("{} / {}", opt(l.latency_mean_s, 2), opt(l.latency_max_s, 2)),
                    ])
                }),
            );
        }
        if self.cells.iter().any(|c| c.timing.is_some()) {
            md.push_str("\n## Deadlines and fail-safe\n\n");
            let ms = |v: Option<f64>| opt(v.map(|s| 1e3 * s), 1);
            table(
                &mut md,
                &[
                    "method",
                    "vehicles",
                    "steps",
                    "deadline misses",
                    "MRMs triggered",
                    "MRM vehicle-steps",
                    "command age p50 / worst p99 / max (s)",
                    "states -> commands worst p99 / max (ms)",
                ],
                self.cells.iter().filter_map(|c| {
                    let t = c.timing.as_ref()?;
                    let rate = t
                        .miss_rate
                        .map_or_else(|| "-".to_owned(), |r| format!("{:.2}%", 100.0 * r));
                    Some(vec![
                        c.method.label().to_owned(),
                        c.vehicles.to_string(),
                        t.steps.to_string(),
                        format!("{} ({rate})", t.steps_missed),
                        t.mrm_triggered.to_string(),
                        t.mrm_vehicle_steps.to_string(),
                        format!(
                            "{} / {} / {}",
                            opt(t.age_p50, 2),
                            opt(t.age_p99_worst, 2),
                            opt(t.age_max, 2)
                        ),
                        format!("{} / {}", ms(t.latency_p99_worst), ms(t.latency_max)),
                    ])
                }),
            );
        }
        self.list_section(&mut md, "Failed episodes (never counted as safe)", |c| {
            &c.failures
        });
        self.list_section(
            &mut md,
            "Attempts that failed to run and were run again",
            |c| &c.retries,
        );
        md
    }

    /// A `## title` section listing `lines` of every cell, if there are any.
    fn list_section(&self, md: &mut String, title: &str, lines: impl Fn(&Cell) -> &Vec<String>) {
        let items: Vec<String> = self
            .cells
            .iter()
            .flat_map(|c| {
                lines(c)
                    .iter()
                    .map(move |f| format!("- {} {} vehicles, {f}", c.method.label(), c.vehicles))
            })
            .collect();
        if !items.is_empty() {
            let _ = write!(md, "\n## {title}\n\n{}\n", items.join("\n"));
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::record::{GroupRounds, PairPet};
    use v2x_core::modes::Mode;

    fn episode(method: &str, n: usize, seed: u64, collision: bool, pets: &[f64]) -> EpisodeRecord {
        let mut e = EpisodeRecord::failed(method, n, seed, String::new(), 1.0);
        e.failure = None;
        e.collision = collision;
        e.pets = pets
            .iter()
            .map(|&pet| PairPet {
                first: "a".into(),
                second: "b".into(),
                pet,
            })
            .collect();
        e.min_pet = pets.iter().copied().reduce(f64::min);
        e.mean_speed = Some(8.0);
        e.mean_delay = Some(1.0 + seed as f64);
        e.rounds = vec![GroupRounds {
            size: 2,
            rounds: 1 + seed as u32,
            level: "intra".into(),
            fallback: false,
        }];
        e
    }

    #[test]
    fn rates_and_rounds_agree_with_the_episodes() {
        let mut eps = vec![
            episode("iign", 4, 0, false, &[2.0, 3.0]),
            episode("iign", 4, 1, true, &[0.5]),
            episode("iign", 4, 2, false, &[]),
        ];
        eps.push(EpisodeRecord::failed(
            "iign",
            4,
            3,
            "bridge timed out".into(),
            9.0,
        ));
        eps[2].earlier_failures = vec!["vehicle_agent_cav1 exited early".into()];
        let s = summarize(&[Method::Mode(Mode::Iign)], &eps);
        let c = &s.cells[0];
        assert_eq!((c.episodes, c.failed, c.collisions), (4, 1, 1));
        assert_eq!(c.collision_rate, Some(1.0 / 3.0));
        assert_eq!(c.safe_passage_rate, 0.5);
        assert_eq!(c.pet.unwrap().pairs, 3);
        assert_eq!(c.pet.unwrap().min, 0.5);
        assert_eq!(c.mean_delay.unwrap().mean, 2.0);
        let r = &s.rounds[0];
        assert_eq!(
            (r.group_size, r.rounds.count, r.rounds.min, r.rounds.max),
            (2, 3, 1.0, 3.0)
        );
        let md = s.markdown();
        assert!(md.contains("| I&IGN | 4 | 4 | 1 | 50% | 33% |"), "{md}");
        assert!(md.contains("seed 3: bridge timed out"));
        assert!(
            md.contains("- I&IGN 4 vehicles, seed 2: vehicle_agent_cav1 exited early"),
            "{md}"
        );
        assert!(c.llm.is_none() && !md.contains("LLM reasoner"));
    }

    #[test]
    fn llm_use_adds_up_over_calls() {
        let mut a = episode("ign", 2, 0, false, &[2.0]);
        a.llm = Some(LlmUse {
            calls: 3,
            valid: 2,
            invalid: 1,
            failed: 0,
            prompt_tokens: 300,
            completion_tokens: 30,
            latency_mean_s: Some(2.0),
            latency_max_s: Some(3.0),
        });
        let mut b = episode("ign", 2, 1, false, &[2.0]);
        b.llm = Some(LlmUse {
            calls: 1,
            valid: 0,
            invalid: 0,
            failed: 1,
            prompt_tokens: 100,
            completion_tokens: 0,
            latency_mean_s: Some(6.0),
            latency_max_s: Some(6.0),
        });
        let s = summarize(&[Method::Mode(Mode::Ign)], &[a, b]);
        let l = s.cells[0].llm.as_ref().unwrap();
        assert_eq!((l.calls, l.invalid, l.failed), (4, 1, 1));
        assert_eq!(l.valid_rate, Some(0.5));
        assert_eq!(l.latency_mean_s, Some(3.0)); // (3 * 2 + 1 * 6) / 4
        assert_eq!(l.latency_max_s, Some(6.0));
        assert_eq!(l.prompt_tokens.unwrap().mean, 200.0);
        assert!(
            s.markdown()
                .contains("| IGN | 2 | 4 | 50% | 1 | 1 | 200 | 15 | 3.00 / 6.00 |"),
            "{}",
            s.markdown()
        );
    }
}
