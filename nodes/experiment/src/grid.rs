//! The experiment grid: methods x vehicle counts x seeds.

use std::fmt;
use std::str::FromStr;

use serde::{Deserialize, Serialize};
use thiserror::Error;
use v2x_core::modes::Mode;

/// A decision method under evaluation: a decision mode of the node graph, or the
/// baseline without it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(into = "&'static str", try_from = "String")]
pub enum Method {
    /// The node graph deciding in this mode.
    Mode(Mode),
    /// highway-env's stock IDM vehicles with the intersection's yield rule, no planner.
    Idm,
}

impl Method {
    /// Every method, in the order of tables and figures.
    pub const ALL: [Method; 6] = [
        Self::Mode(Mode::Ivd),
        Self::Mode(Mode::Ign),
        Self::Mode(Mode::Iign),
        Self::Mode(Mode::Fcfs),
        Self::Idm,
        Self::Mode(Mode::Optimal),
    ];

    /// The name on the command line and in records.
    pub fn name(self) -> &'static str {
        match self {
            Self::Mode(m) => m.name(),
            Self::Idm => "idm",
        }
    }

    /// The label used in tables and figures.
    pub fn label(self) -> &'static str {
        match self {
            Self::Mode(m) => m.label(),
            Self::Idm => "IDM",
        }
    }

    /// The decision mode of the graph; `None` for the baseline, which runs no node.
    pub fn mode(self) -> Option<Mode> {
        match self {
            Self::Mode(m) => Some(m),
            Self::Idm => None,
        }
    }

    fn rank(self) -> usize {
        Self::ALL
            .iter()
            .position(|m| *m == self)
            .expect("every method is in ALL")
    }
}

impl PartialOrd for Method {
    fn partial_cmp(&self, other: &Self) -> Option<std::cmp::Ordering> {
        Some(self.cmp(other))
    }
}

/// In the order of [`Method::ALL`].
impl Ord for Method {
    fn cmp(&self, other: &Self) -> std::cmp::Ordering {
        self.rank().cmp(&other.rank())
    }
}

impl From<Mode> for Method {
    fn from(mode: Mode) -> Self {
        Self::Mode(mode)
    }
}

impl From<Method> for &'static str {
    fn from(method: Method) -> Self {
        method.name()
    }
}

impl TryFrom<String> for Method {
    type Error = GridError;
    fn try_from(s: String) -> Result<Self, GridError> {
        s.parse()
    }
}

impl fmt::Display for Method {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// Errors in a grid specification.
#[derive(Debug, Error, PartialEq)]
pub enum GridError {
    /// A method name outside the vocabulary.
    #[error("unknown method {0:?} (expected ivd, ign, iign, fcfs, idm or optimal)")]
    UnknownMethod(String),
    /// A vehicle or seed list that does not parse.
    #[error("bad number list {0:?} (expected e.g. 2,4,8 or 0-9)")]
    BadList(String),
    /// A list with nothing in it (which one: methods, vehicles or seeds).
    #[error("empty {0} list")]
    Empty(&'static str),
}

impl FromStr for Method {
    type Err = GridError;
    fn from_str(s: &str) -> Result<Self, GridError> {
        Self::ALL
            .into_iter()
            .find(|m| m.name() == s.trim().to_ascii_lowercase())
            .ok_or_else(|| GridError::UnknownMethod(s.to_owned()))
    }
}

/// Parses `"0-9"`, `"2,4,8"` or `"0,3,5-7"` into ascending, de-duplicated numbers.
pub fn parse_list<T>(spec: &str) -> Result<Vec<T>, GridError>
where
    T: FromStr + Ord + Copy + TryFrom<u64>,
{
    let bad = || GridError::BadList(spec.to_owned());
    let number = |s: &str| -> Result<u64, GridError> { s.trim().parse::<u64>().map_err(|_| bad()) };
    let mut out = Vec::new();
    for part in spec.split(',').filter(|p| !p.trim().is_empty()) {
        let (lo, hi) = match part.split_once('-') {
            Some((a, b)) => (number(a)?, number(b)?),
            None => (number(part)?, number(part)?),
        };
        if lo > hi || hi - lo > 100_000 {
            return Err(bad());
        }
        for v in lo..=hi {
            out.push(T::try_from(v).map_err(|_| bad())?);
        }
    }
    out.sort();
    out.dedup();
    Ok(out)
}

/// Every episode to run, in a stable order.
#[derive(Debug, Clone, PartialEq)]
pub struct Grid {
    /// Decision methods, outermost loop.
    pub methods: Vec<Method>,
    /// Vehicle counts per episode.
    pub vehicles: Vec<usize>,
    /// Scenario seeds: the same seed gives every method the same traffic.
    pub seeds: Vec<u64>,
}

impl Grid {
    /// Parses the three lists of the command line.
    pub fn parse(methods: &str, vehicles: &str, seeds: &str) -> Result<Self, GridError> {
        let methods = methods
            .split(',')
            .filter(|m| !m.trim().is_empty())
            .map(Method::from_str)
            .collect::<Result<Vec<_>, _>>()?;
        let grid = Self {
            methods,
            vehicles: parse_list(vehicles)?,
            seeds: parse_list(seeds)?,
        };
        for (name, empty) in [
            ("method", grid.methods.is_empty()),
            (
                "vehicle count",
                grid.vehicles.is_empty() || grid.vehicles.contains(&0),
            ),
            ("seed", grid.seeds.is_empty()),
        ] {
            if empty {
                return Err(GridError::Empty(name));
            }
        }
        Ok(grid)
    }

    /// `(method, vehicles, seed)` for every episode.
    pub fn episodes(&self) -> Vec<(Method, usize, u64)> {
        let mut out = Vec::new();
        for &m in &self.methods {
            for &n in &self.vehicles {
                for &s in &self.seeds {
                    out.push((m, n, s));
                }
            }
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_the_paper_grid() {
        let g = Grid::parse("ivd,ign,iign", "2,4,8", "0-9").unwrap();
        assert_eq!(
            g.methods,
            Mode::ALL[..3]
                .iter()
                .map(|&m| Method::Mode(m))
                .collect::<Vec<_>>()
        );
        assert_eq!(g.vehicles, vec![2, 4, 8]);
        assert_eq!(g.seeds, (0..10).collect::<Vec<u64>>());
        assert_eq!(g.episodes().len(), 90);
    }

    #[test]
    fn methods_are_named_as_before() {
        let names: Vec<&str> = Method::ALL.iter().map(|m| m.name()).collect();
        assert_eq!(names, ["ivd", "ign", "iign", "fcfs", "idm", "optimal"]);
        for m in Method::ALL {
            assert_eq!(m.name().parse::<Method>().unwrap(), m);
            assert_eq!(serde_json::to_value(m).unwrap(), m.name());
            assert_eq!(
                serde_json::from_value::<Method>(m.name().into()).unwrap(),
                m
            );
        }
        assert_eq!(Method::Mode(Mode::Iign).label(), "I&IGN");
        assert!(
            Method::Mode(Mode::Fcfs) < Method::Idm && Method::Idm < Method::Mode(Mode::Optimal)
        );
    }

    #[test]
    fn mixed_lists_and_errors() {
        assert_eq!(parse_list::<u64>("5-7,0,3,6").unwrap(), vec![0, 3, 5, 6, 7]);
        assert_eq!(
            parse_list::<u64>("7-5"),
            Err(GridError::BadList("7-5".into()))
        );
        assert_eq!(parse_list::<u64>("a"), Err(GridError::BadList("a".into())));
        assert_eq!(
            Grid::parse("ivd,xyz", "2", "0"),
            Err(GridError::UnknownMethod("xyz".into()))
        );
        assert_eq!(
            Grid::parse("ivd", "0", "0"),
            Err(GridError::Empty("vehicle count"))
        );
        assert_eq!(Grid::parse("", "2", "0"), Err(GridError::Empty("method")));
    }
}
