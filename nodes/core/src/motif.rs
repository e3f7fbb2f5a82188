//! Motif adjacency matrices (paper Eq. 4), a port of PyPI `motifcluster` 0.2.3.
//!
//! [`motif_adjacency`] reproduces
//! `motifcluster.motifadjacency.build_motif_adjacency_matrix(adj, motif, type, weight, "dense")`
//! (Underwood, Elliott, Cucuringu 2020) for every motif, type and weighting; the
//! fixtures in `tests/data/motif_fixtures.json` check it to 1e-9 relative.
//!
//! Entry `(i, j)` of the MAM sums the weights of all motif instances that contain
//! both `i` and `j`. As in Underwood et al., each motif is a sum of terms
//! `A ∘ (B · C)` (Hadamard product of an indicator with a matrix product) built from
//! the matrices of the input `G`:
//!
//! | matrix | entry `(i, j)`, always 0 on the diagonal except `G` |
//! |---|---|
//! | `G`  | `G[i][j]`, the input itself, diagonal included |
//! | `J`  | 1 if `G[i][j] > 0` |
//! | `Js`, `Gs` | single edges: `J[i][j]` and not `J[j][i]`; `Gs` carries `G[i][j]` |
//! | `Jd`, `Gd` | double edges: `J[i][j]` and `J[j][i]`; `Gd = G[i][j] + G[j][i]` |
//! | `Gp` | `G[i][j] * G[j][i]` |
//! | `Jn` | 1 (distinct vertices) |
//! | `J0` | 1 if `G[i][j] + G[j][i] == 0` (missing edge) |
//!
//! Each motif is stored once, as its functional unweighted formula. The structural
//! formula substitutes `J -> Js` and `Jn -> J0`; the mean weighting sums, for every
//! edge factor in turn, the term with that factor replaced by its weighted matrix
//! (`J -> G`, `Js -> Gs`, `Jd -> Gd`) and divides by the motif's edge count; the product
//! weighting replaces every edge factor (`J -> G`, `Js -> Gs`, `Jd -> Gp`). This is the
//! construction of the paper and gives motifcluster's code term by term.
//!
//! Behaviour carried over from motifcluster on purpose:
//! - **Self-loops.** Every indicator drops the diagonal, but `G` is the raw input, so a
//!   self-loop weight `G[i][i]` does enter functional mean/product MAMs (Ms then has
//!   diagonal `2 G[i][i]`). The influence matrices of this crate have a zero diagonal,
//!   so this never matters there; zero the diagonal first to ignore self-loops.
//! - **M4 and Md have no separate structural type.** Their only instances (the complete
//!   bidirected triangle, the double edge) are already induced subgraphs, so motifcluster
//!   ignores `type` for them and so does this module: struc gives the func result.
//!
//! Unlike motifcluster, the input is validated: it must be square with finite,
//! non-negative entries ([`validate_adjacency`]).
//!
//! # Default motif
//! The paper uses the functional, mean-weighted MAM of the cumulative influence `F` but
//! does not name the motif. The default is **Ms** (a single edge), giving `F + Fᵀ`:
//! - The 3-node motifs M1..M13 count only vehicles that sit in a motif with a third
//!   vehicle. With 2 vehicles they vanish, and a conflicting pair with no third
//!   vehicle involved (the most common conflict at an intersection) would get MAM 0
//!   and be split, although exactly that pair has to negotiate.
//! - `F` already holds the higher-order structure: Eq. 3 sums influence over every
//!   path, so a chain `a -> b -> c` gives `F[a][c] > 0`, and mutual influence adds up
//!   in `F[i][j] + F[j][i]`. Ms keeps both chain and mutual influence, for any n.
//! - Structural Ms would drop every mutual pair (it keeps only one-way edges), hence
//!   functional. For Ms, mean and product weighting coincide.
//!
//! The best 3-node alternative for `F` is **M5** (feed-forward triangle): the support of
//! `F` is transitively closed, so every influence chain `i -> k -> j` closes into an M5
//! instance (functionally; structural M9, a chain without the shortcut, cannot occur
//! in `F` at all). **M4** (all six edges) groups only fully mutual triples.

use std::fmt;
use std::str::FromStr;

use nalgebra::DMatrix;
use serde::{Deserialize, Serialize};

use crate::error::{CoreError, CoreResult};

/// The motifs of motifcluster: single edge `Ms`, double edge `Md` and the 13
/// connected 3-node motifs `M1..M13` of Benson, Gleich, Leskovec (2016).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum Motif {
    /// Single edge `u -> v` (structural: one-way only).
    Ms,
    /// Double edge `u <-> v`.
    Md,
    /// Directed 3-cycle `u -> v -> w -> u`.
    M1,
    /// 3-cycle with one double edge: `u <-> v`, `v -> w`, `w -> u`.
    M2,
    /// 3-cycle with two double edges: `u <-> v <-> w`, `w -> u`.
    M3,
    /// Complete bidirected triangle (all six edges).
    M4,
    /// Feed-forward triangle: `u -> v -> w` and the shortcut `u -> w`.
    M5,
    /// One vertex pointing at both ends of a double edge: `u -> v`, `u -> w`, `v <-> w`.
    M6,
    /// Both ends of a double edge pointing at one vertex: `v -> u`, `w -> u`, `v <-> w`.
    M7,
    /// Out-star: `u -> v`, `u -> w`.
    M8,
    /// Chain: `u -> v -> w`.
    M9,
    /// In-star: `v -> u`, `w -> u`.
    M10,
    /// Double edge with an edge out of it: `u <-> v`, `u -> w`.
    M11,
    /// Double edge with an edge into it: `u <-> v`, `w -> u`.
    M12,
    /// Two double edges: `u <-> v <-> w`.
    M13,
}

/// Functional (instances are subgraphs) or structural (induced subgraphs).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum MotifType {
    /// Every subgraph with the motif's edges counts, extra edges allowed.
    Func,
    /// Only induced subgraphs count: no edges beyond the motif's.
    Struc,
}

/// Weight of one motif instance: 1, the mean or the product of its edge weights.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Weighting {
    /// Every instance weighs 1.
    Unweighted,
    /// The mean of its edge weights.
    Mean,
    /// The product of its edge weights.
    Product,
}

/// The default motif; see the module docs for why.
pub const DEFAULT_MOTIF: Motif = Motif::Ms;
/// The paper's motif type.
pub const DEFAULT_MOTIF_TYPE: MotifType = MotifType::Func;
/// The paper's weighting.
pub const DEFAULT_WEIGHTING: Weighting = Weighting::Mean;

impl Motif {
    /// Every motif, in motifcluster's order.
    pub const ALL: [Motif; 15] = [
        Motif::Ms,
        Motif::Md,
        Motif::M1,
        Motif::M2,
        Motif::M3,
        Motif::M4,
        Motif::M5,
        Motif::M6,
        Motif::M7,
        Motif::M8,
        Motif::M9,
        Motif::M10,
        Motif::M11,
        Motif::M12,
        Motif::M13,
    ];

    /// The name motifcluster uses: "Ms", "Md", "M1".."M13".
    pub const fn name(self) -> &'static str {
        match self {
            Motif::Ms => "Ms",
            Motif::Md => "Md",
            Motif::M1 => "M1",
            Motif::M2 => "M2",
            Motif::M3 => "M3",
            Motif::M4 => "M4",
            Motif::M5 => "M5",
            Motif::M6 => "M6",
            Motif::M7 => "M7",
            Motif::M8 => "M8",
            Motif::M9 => "M9",
            Motif::M10 => "M10",
            Motif::M11 => "M11",
            Motif::M12 => "M12",
            Motif::M13 => "M13",
        }
    }

    /// Number of vertices of the motif (2 for Ms and Md, else 3). A graph with fewer
    /// vertices has an all-zero MAM.
    pub const fn vertex_count(self) -> usize {
        match self {
            Motif::Ms | Motif::Md => 2,
            _ => 3,
        }
    }

    /// `|E_M|`, the number of directed edges (a double edge counts 2); the mean
    /// weighting divides by it.
    pub const fn edge_count(self) -> usize {
        match self {
            Motif::Ms => 1,
            Motif::Md | Motif::M8 | Motif::M9 | Motif::M10 => 2,
            Motif::M1 | Motif::M5 | Motif::M11 | Motif::M12 => 3,
            Motif::M2 | Motif::M6 | Motif::M7 | Motif::M13 => 4,
            Motif::M3 => 5,
            Motif::M4 => 6,
        }
    }

    /// The functional unweighted formula, as in motifcluster (`J`, `Jd`, `Jn` only).
    fn formula(self) -> Formula {
        use Factor::{Jd, Jn, Jt, J};
        use Term::{Edge, Tri};
        let (sym, once): (&'static [Term], &'static [Term]) = match self {
            Motif::Ms => (&[Edge(J)], &[]),
            Motif::Md => (&[], &[Edge(Jd)]),
            Motif::M1 => (&[Tri(Jt, J, J)], &[]),
            Motif::M2 => (&[Tri(Jt, Jd, J), Tri(Jt, J, Jd), Tri(Jd, J, J)], &[]),
            Motif::M3 => (&[Tri(J, Jd, Jd), Tri(Jd, Jd, J), Tri(Jd, J, Jd)], &[]),
            Motif::M4 => (&[], &[Tri(Jd, Jd, Jd)]),
            Motif::M5 => (&[Tri(J, J, J), Tri(J, J, Jt), Tri(J, Jt, J)], &[]),
            Motif::M6 => (&[Tri(J, J, Jd)], &[Tri(Jd, Jt, J)]),
            Motif::M7 => (&[Tri(J, Jd, J)], &[Tri(Jd, J, Jt)]),
            Motif::M8 => (&[Tri(J, J, Jn)], &[Tri(Jn, Jt, J)]),
            Motif::M9 => (&[Tri(J, Jn, Jt), Tri(Jn, J, J), Tri(J, Jt, Jn)], &[]),
            Motif::M10 => (&[Tri(J, Jn, J)], &[Tri(Jn, J, Jt)]),
            Motif::M11 => (&[Tri(Jd, J, Jn), Tri(Jn, Jd, J), Tri(J, Jd, Jn)], &[]),
            Motif::M12 => (&[Tri(Jd, Jn, J), Tri(Jn, J, Jd), Tri(J, Jn, Jd)], &[]),
            Motif::M13 => (&[Tri(Jd, Jd, Jn)], &[Tri(Jn, Jd, Jd)]),
        };
        Formula { sym, once }
    }
}

impl MotifType {
    /// Both types.
    pub const ALL: [MotifType; 2] = [MotifType::Func, MotifType::Struc];

    /// The name motifcluster uses: "func" or "struc".
    pub const fn name(self) -> &'static str {
        match self {
            MotifType::Func => "func",
            MotifType::Struc => "struc",
        }
    }
}

impl Weighting {
    /// Every weighting.
    pub const ALL: [Weighting; 3] = [Weighting::Unweighted, Weighting::Mean, Weighting::Product];

    /// The name motifcluster uses: "unweighted", "mean" or "product".
    pub const fn name(self) -> &'static str {
        match self {
            Weighting::Unweighted => "unweighted",
            Weighting::Mean => "mean",
            Weighting::Product => "product",
        }
    }
}

/// `Default`, `Display` (the motifcluster name) and `FromStr` (that name in any
/// case, else the given error) for the option enums.
macro_rules! named_option {
    ($($ty:ident: default $default:ident, unknown $error:ident;)*) => {$(
        impl Default for $ty {
            fn default() -> Self {
                $default
            }
        }

        impl fmt::Display for $ty {
            fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
                f.write_str(self.name())
            }
        }

        impl FromStr for $ty {
            type Err = CoreError;

            fn from_str(s: &str) -> Result<Self, Self::Err> {
                $ty::ALL
                    .into_iter()
                    .find(|x| x.name().eq_ignore_ascii_case(s))
                    .ok_or_else(|| CoreError::$error(s.to_owned()))
            }
        }
    )*};
}

named_option! {
    Motif: default DEFAULT_MOTIF, unknown UnknownMotif;
    MotifType: default DEFAULT_MOTIF_TYPE, unknown UnknownMotifType;
    Weighting: default DEFAULT_WEIGHTING, unknown UnknownWeighting;
}

/// Checks that `adj` is square with finite, non-negative entries.
pub fn validate_adjacency(adj: &DMatrix<f64>) -> CoreResult<()> {
    let (rows, cols) = adj.shape();
    if rows != cols {
        return Err(CoreError::NotSquare {
            row: 0,
            len: cols,
            expected: rows,
        });
    }
    for col in 0..cols {
        for row in 0..rows {
            let value = adj[(row, col)];
            if !(value.is_finite() && value >= 0.0) {
                return Err(CoreError::BadEntry { row, col, value });
            }
        }
    }
    Ok(())
}

/// Builds a square matrix from rows (as parsed from JSON). Checks only the shape;
/// [`motif_adjacency`] checks the entries.
pub fn matrix_from_rows(rows: &[Vec<f64>]) -> CoreResult<DMatrix<f64>> {
    let n = rows.len();
    if let Some((row, r)) = rows.iter().enumerate().find(|(_, r)| r.len() != n) {
        return Err(CoreError::NotSquare {
            row,
            len: r.len(),
            expected: n,
        });
    }
    Ok(DMatrix::from_fn(n, n, |i, j| rows[i][j]))
}

/// The motif adjacency matrix of the weighted digraph `adj` (row = source), exactly
/// as motifcluster's dense `build_motif_adjacency_matrix`. The result is symmetric.
///
/// Errors: [`CoreError::NotSquare`] or [`CoreError::BadEntry`] (negative, NaN or
/// infinite entry) from [`validate_adjacency`].
pub fn motif_adjacency(
    adj: &DMatrix<f64>,
    motif: Motif,
    kind: MotifType,
    weighting: Weighting,
) -> CoreResult<DMatrix<f64>> {
    validate_adjacency(adj)?;
    let n = adj.nrows();
    let formula = motif.formula();
    let terms = || {
        let sym = formula
            .sym
            .iter()
            .flat_map(|&t| t.variants(kind, weighting));
        let once = formula
            .once
            .iter()
            .flat_map(|&t| t.variants(kind, weighting));
        sym.map(|t| (true, t)).chain(once.map(|t| (false, t)))
    };

    let mut basis = Basis::new(adj);
    for (_, term) in terms() {
        term.factors().for_each(|f| basis.ensure(f));
    }

    let mut sym = DMatrix::zeros(n, n);
    let mut out = DMatrix::zeros(n, n);
    let mut product = DMatrix::zeros(n, n);
    for (symmetrize, term) in terms() {
        let acc = if symmetrize { &mut sym } else { &mut out };
        match term {
            Term::Edge(x) => *acc += basis.get(x),
            Term::Tri(a, b, c) => {
                product.gemm(1.0, basis.get(b), basis.get(c), 0.0);
                acc.zip_zip_apply(basis.get(a), &product, |s, a, p| *s += a * p);
            }
        }
    }

    // out += sym + symᵀ, then the mean divides by |E_M| (as motifcluster: a division).
    let divisor = match weighting {
        Weighting::Mean => motif.edge_count() as f64,
        Weighting::Unweighted | Weighting::Product => 1.0,
    };
    for j in 0..n {
        for i in 0..n {
            out[(i, j)] = (out[(i, j)] + sym[(i, j)] + sym[(j, i)]) / divisor;
        }
    }
    Ok(out)
}

/// The matrices of the formulas (see the module docs); `...t` is the transpose.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Factor {
    G,
    Gt,
    Gs,
    Gst,
    Gd,
    Gp,
    J,
    Jt,
    Js,
    Jst,
    Jd,
    Jn,
    J0,
}

const FACTOR_COUNT: usize = Factor::J0 as usize + 1;

impl Factor {
    /// Entry `(i, j)` of this matrix for the input `a`.
    fn entry(self, a: &DMatrix<f64>, i: usize, j: usize) -> f64 {
        let edge = |i: usize, j: usize| i != j && a[(i, j)] > 0.0;
        let indicator = |b: bool| if b { 1.0 } else { 0.0 };
        let single = |i, j| edge(i, j) && !edge(j, i);
        let double = edge(i, j) && edge(j, i);
        match self {
            Factor::G => a[(i, j)],
            Factor::Gt => a[(j, i)],
            Factor::Gs if single(i, j) => a[(i, j)],
            Factor::Gst if single(j, i) => a[(j, i)],
            Factor::Gs | Factor::Gst => 0.0,
            Factor::Gd if double => a[(i, j)] + a[(j, i)],
            Factor::Gd => 0.0,
            Factor::Gp if i != j => a[(i, j)] * a[(j, i)],
            Factor::Gp => 0.0,
            Factor::J => indicator(edge(i, j)),
            Factor::Jt => indicator(edge(j, i)),
            Factor::Js => indicator(single(i, j)),
            Factor::Jst => indicator(single(j, i)),
            Factor::Jd => indicator(double),
            Factor::Jn => indicator(i != j),
            Factor::J0 => indicator(i != j && a[(i, j)] + a[(j, i)] == 0.0),
        }
    }

    /// The structural counterpart: subgraphs become induced subgraphs.
    fn structural(self) -> Self {
        match self {
            Factor::J => Factor::Js,
            Factor::Jt => Factor::Jst,
            Factor::Jn => Factor::J0,
            other => other,
        }
    }

    /// The weighted counterpart of an edge indicator, `None` for the vertex
    /// indicators `Jn`, `J0` (and for matrices that are already weighted).
    fn weighted(self, weighting: Weighting) -> Option<Self> {
        match (self, weighting) {
            (Factor::J, _) => Some(Factor::G),
            (Factor::Jt, _) => Some(Factor::Gt),
            (Factor::Js, _) => Some(Factor::Gs),
            (Factor::Jst, _) => Some(Factor::Gst),
            (Factor::Jd, Weighting::Product) => Some(Factor::Gp),
            (Factor::Jd, _) => Some(Factor::Gd),
            _ => None,
        }
    }
}

/// One summand: a matrix `X`, or `A ∘ (B · C)`.
#[derive(Debug, Clone, Copy)]
enum Term {
    Edge(Factor),
    Tri(Factor, Factor, Factor),
}

impl Term {
    fn map(self, f: impl Fn(Factor) -> Factor) -> Self {
        match self {
            Term::Edge(x) => Term::Edge(f(x)),
            Term::Tri(a, b, c) => Term::Tri(f(a), f(b), f(c)),
        }
    }

    fn factors(self) -> impl Iterator<Item = Factor> {
        let list = match self {
            Term::Edge(x) => [Some(x), None, None],
            Term::Tri(a, b, c) => [Some(a), Some(b), Some(c)],
        };
        list.into_iter().flatten()
    }

    /// The summands this functional unweighted term becomes for `kind` and
    /// `weighting` (in motifcluster's order for the mean: last factor first).
    fn variants(self, kind: MotifType, weighting: Weighting) -> impl Iterator<Item = Term> {
        let term = match kind {
            MotifType::Func => self,
            MotifType::Struc => self.map(Factor::structural),
        };
        let mut out = [None; 3];
        match weighting {
            Weighting::Unweighted => out[0] = Some(term),
            Weighting::Product => {
                out[0] = Some(term.map(|f| f.weighted(weighting).unwrap_or(f)));
            }
            Weighting::Mean => match term {
                Term::Edge(x) => out[0] = x.weighted(weighting).map(Term::Edge),
                Term::Tri(a, b, c) => {
                    out[0] = c.weighted(weighting).map(|w| Term::Tri(a, b, w));
                    out[1] = b.weighted(weighting).map(|w| Term::Tri(a, w, c));
                    out[2] = a.weighted(weighting).map(|w| Term::Tri(w, b, c));
                }
            },
        }
        out.into_iter().flatten()
    }
}

/// A motif's MAM is `S + Sᵀ + O`, with `S` the sum of `sym` and `O` of `once`.
struct Formula {
    sym: &'static [Term],
    once: &'static [Term],
}

/// The factor matrices of one input, built on demand.
struct Basis<'a> {
    adj: &'a DMatrix<f64>,
    mats: [Option<DMatrix<f64>>; FACTOR_COUNT],
}

impl<'a> Basis<'a> {
    fn new(adj: &'a DMatrix<f64>) -> Self {
        Self {
            adj,
            mats: Default::default(),
        }
    }

    fn ensure(&mut self, f: Factor) {
        let adj = self.adj;
        let n = adj.nrows();
        self.mats[f as usize]
            .get_or_insert_with(|| DMatrix::from_fn(n, n, |i, j| f.entry(adj, i, j)));
    }

    /// The matrix of `f`; `ensure(f)` must have been called.
    fn get(&self, f: Factor) -> &DMatrix<f64> {
        self.mats[f as usize]
            .as_ref()
            .expect("Basis::ensure runs for every factor before get")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn m(rows: &[&[f64]]) -> DMatrix<f64> {
        matrix_from_rows(&rows.iter().map(|r| r.to_vec()).collect::<Vec<_>>()).unwrap()
    }

    fn mam(adj: &DMatrix<f64>, motif: Motif, kind: MotifType, w: Weighting) -> DMatrix<f64> {
        motif_adjacency(adj, motif, kind, w).unwrap()
    }

    fn assert_close(got: &DMatrix<f64>, want: &DMatrix<f64>) {
        assert_eq!(got.shape(), want.shape());
        for (g, w) in got.iter().zip(want.iter()) {
            assert!(
                (g - w).abs() <= 1e-12 * w.abs().max(1.0),
                "got\n{got}want\n{want}"
            );
        }
    }

    /// Directed 3-cycle 0 -> 1 -> 2 -> 0 with weights 1, 2, 3.
    fn cycle() -> DMatrix<f64> {
        m(&[&[0.0, 1.0, 0.0], &[0.0, 0.0, 2.0], &[3.0, 0.0, 0.0]])
    }

    #[test]
    fn directed_triangle_by_hand() {
        let g = cycle();
        let ones = DMatrix::from_fn(3, 3, |i, j| if i == j { 0.0 } else { 1.0 });
        // One M1 instance containing every pair: weight 1, mean 2, product 6.
        for kind in MotifType::ALL {
            assert_close(&mam(&g, Motif::M1, kind, Weighting::Unweighted), &ones);
            assert_close(&mam(&g, Motif::M1, kind, Weighting::Mean), &(&ones * 2.0));
            assert_close(
                &mam(&g, Motif::M1, kind, Weighting::Product),
                &(&ones * 6.0),
            );
        }
        // No reciprocal edges, no feed-forward loop.
        for motif in [
            Motif::Md,
            Motif::M2,
            Motif::M3,
            Motif::M4,
            Motif::M5,
            Motif::M13,
        ] {
            assert_eq!(
                mam(&g, motif, MotifType::Func, Weighting::Mean),
                DMatrix::zeros(3, 3)
            );
        }
        // Ms: the symmetrized graph.
        assert_close(
            &mam(&g, Motif::Ms, MotifType::Func, Weighting::Mean),
            &(&g + g.transpose()),
        );
        // Functional M9 (path a -> b -> c): the three 2-paths, each through all pairs;
        // structural M9 needs the ends unconnected, which never holds in a triangle.
        let paths = mam(&g, Motif::M9, MotifType::Func, Weighting::Unweighted);
        assert_close(&paths, &(&ones * 3.0));
        assert_eq!(
            mam(&g, Motif::M9, MotifType::Struc, Weighting::Unweighted),
            DMatrix::zeros(3, 3)
        );
        // Mean of M9 for pair (0, 1): paths 0-1-2 (1+2)/2, 2-0-1 (3+1)/2, 1-2-0 (2+3)/2.
        let mean = mam(&g, Motif::M9, MotifType::Func, Weighting::Mean);
        assert!((mean[(0, 1)] - (1.5 + 2.0 + 2.5)).abs() < 1e-12);
    }

    #[test]
    fn feed_forward_and_double_edge_by_hand() {
        // 0 -> 1 (1), 1 -> 2 (2), 0 -> 2 (4), 2 -> 0 (8). Functionally the subgraph
        // 0 -> 1 -> 2, 0 -> 2 is one feed-forward loop (M5).
        let g = m(&[&[0.0, 1.0, 4.0], &[0.0, 0.0, 2.0], &[8.0, 0.0, 0.0]]);
        let func = mam(&g, Motif::M5, MotifType::Func, Weighting::Mean);
        let struc = mam(&g, Motif::M5, MotifType::Struc, Weighting::Mean);
        let ff = (1.0 + 2.0 + 4.0) / 3.0;
        assert!((func[(0, 1)] - ff).abs() < 1e-12 && (func[(1, 2)] - ff).abs() < 1e-12);
        // Structurally 0 <-> 2 is a double edge, so the triangle is M6/M7-like, not M5.
        assert_eq!(struc, DMatrix::zeros(3, 3));
        // Md: the pair 0 <-> 2 only; mean (4+8)/2, product 32.
        let md_mean = mam(&g, Motif::Md, MotifType::Func, Weighting::Mean);
        let md_prod = mam(&g, Motif::Md, MotifType::Func, Weighting::Product);
        assert_eq!(
            (md_mean[(0, 2)], md_mean[(2, 0)], md_mean[(0, 1)]),
            (6.0, 6.0, 0.0)
        );
        assert_eq!(md_prod[(0, 2)], 32.0);
    }

    #[test]
    fn output_is_symmetric_for_every_combination() {
        let g = m(&[
            &[0.0, 0.4, 0.0, 1.2],
            &[0.9, 0.0, 0.3, 0.0],
            &[0.5, 0.7, 0.0, 0.2],
            &[0.0, 0.6, 0.8, 0.0],
        ]);
        for motif in Motif::ALL {
            for kind in MotifType::ALL {
                for w in Weighting::ALL {
                    let x = mam(&g, motif, kind, w);
                    assert_close(&x, &x.transpose());
                    assert!(
                        x.iter().all(|v| v.is_finite() && *v >= 0.0),
                        "{motif} {kind} {w}"
                    );
                }
            }
        }
    }

    #[test]
    fn three_node_motifs_vanish_on_two_vertices() {
        let g = m(&[&[0.0, 0.7], &[0.3, 0.0]]);
        for motif in Motif::ALL.into_iter().filter(|m| m.vertex_count() == 3) {
            assert_eq!(
                mam(&g, motif, MotifType::Func, Weighting::Mean),
                DMatrix::zeros(2, 2)
            );
        }
        let ms = mam(&g, DEFAULT_MOTIF, DEFAULT_MOTIF_TYPE, DEFAULT_WEIGHTING);
        assert_close(&ms, &m(&[&[0.0, 1.0], &[1.0, 0.0]]));
    }

    #[test]
    fn m4_and_md_structural_equal_functional() {
        let g = m(&[&[0.0, 0.4, 0.3], &[0.9, 0.0, 0.3], &[0.5, 0.7, 0.0]]);
        for motif in [Motif::M4, Motif::Md] {
            for w in Weighting::ALL {
                let func = mam(&g, motif, MotifType::Func, w);
                assert_eq!(func, mam(&g, motif, MotifType::Struc, w));
                assert!(func[(0, 1)] > 0.0);
            }
        }
    }

    #[test]
    fn self_loops_enter_functional_weighted_only() {
        let g = m(&[&[5.0, 1.0], &[0.0, 0.0]]);
        let func = mam(&g, Motif::Ms, MotifType::Func, Weighting::Mean);
        assert_eq!(func, m(&[&[10.0, 1.0], &[1.0, 0.0]]));
        let unweighted = mam(&g, Motif::Ms, MotifType::Func, Weighting::Unweighted);
        assert_eq!(unweighted, m(&[&[0.0, 1.0], &[1.0, 0.0]]));
        let struc = mam(&g, Motif::Ms, MotifType::Struc, Weighting::Mean);
        assert_eq!(struc, m(&[&[0.0, 1.0], &[1.0, 0.0]]));
    }

    #[test]
    fn empty_and_zero_graphs() {
        let empty = DMatrix::<f64>::zeros(0, 0);
        assert_eq!(
            mam(&empty, Motif::M1, MotifType::Func, Weighting::Mean).shape(),
            (0, 0)
        );
        let zero = DMatrix::<f64>::zeros(4, 4);
        for motif in Motif::ALL {
            assert_eq!(mam(&zero, motif, MotifType::Struc, Weighting::Mean), zero);
        }
    }

    #[test]
    fn rejects_bad_input() {
        let not_square = DMatrix::<f64>::zeros(2, 3);
        assert_eq!(
            motif_adjacency(&not_square, Motif::M1, MotifType::Func, Weighting::Mean),
            Err(CoreError::NotSquare {
                row: 0,
                len: 3,
                expected: 2
            })
        );
        for value in [-0.5, f64::NAN, f64::INFINITY] {
            let mut g = DMatrix::<f64>::zeros(3, 3);
            g[(2, 1)] = value;
            match validate_adjacency(&g) {
                Err(CoreError::BadEntry {
                    row: 2,
                    col: 1,
                    value: v,
                }) => {
                    assert_eq!(v.to_bits(), value.to_bits())
                }
                other => panic!("{value}: {other:?}"),
            }
            assert!(motif_adjacency(&g, Motif::Ms, MotifType::Func, Weighting::Mean).is_err());
        }
        let ragged = vec![vec![0.0, 1.0], vec![1.0]];
        assert_eq!(
            matrix_from_rows(&ragged),
            Err(CoreError::NotSquare {
                row: 1,
                len: 1,
                expected: 2
            })
        );
        let wide = vec![vec![0.0, 1.0, 2.0], vec![1.0, 0.0, 2.0]];
        assert_eq!(
            matrix_from_rows(&wide),
            Err(CoreError::NotSquare {
                row: 0,
                len: 3,
                expected: 2
            })
        );
        assert_eq!(matrix_from_rows(&[]).unwrap().shape(), (0, 0));
    }

    #[test]
    fn names_parse_and_print() {
        for motif in Motif::ALL {
            assert_eq!(motif.to_string().parse::<Motif>(), Ok(motif));
            assert_eq!(motif.name().to_lowercase().parse::<Motif>(), Ok(motif));
            let json = serde_json::to_string(&motif).unwrap();
            assert_eq!(json, format!("\"{motif}\""));
        }
        assert_eq!(
            "M14".parse::<Motif>(),
            Err(CoreError::UnknownMotif("M14".into()))
        );
        assert_eq!(
            "".parse::<Motif>(),
            Err(CoreError::UnknownMotif(String::new()))
        );
        assert_eq!("FUNC".parse::<MotifType>(), Ok(MotifType::Func));
        assert_eq!("Struc".parse::<MotifType>(), Ok(MotifType::Struc));
        assert_eq!(
            "both".parse::<MotifType>(),
            Err(CoreError::UnknownMotifType("both".into()))
        );
        for w in Weighting::ALL {
            assert_eq!(w.to_string().parse::<Weighting>(), Ok(w));
            assert_eq!(serde_json::to_string(&w).unwrap(), format!("\"{w}\""));
        }
        assert_eq!(
            "max".parse::<Weighting>(),
            Err(CoreError::UnknownWeighting("max".into()))
        );
        assert_eq!(
            serde_json::to_string(&MotifType::Struc).unwrap(),
            "\"struc\""
        );
    }

    #[test]
    fn edge_counts_match_formulas() {
        // With 0/1 weights every instance has mean and product 1, so the mean MAM
        // equals the unweighted one only if `edge_count` is the right divisor.
        let ones = DMatrix::from_fn(4, 4, |i, j| if i == j { 0.0 } else { 1.0 });
        let g = m(&[
            &[0.0, 1.0, 0.0, 1.0],
            &[1.0, 0.0, 1.0, 0.0],
            &[1.0, 0.0, 0.0, 0.0],
            &[0.0, 1.0, 1.0, 0.0],
        ]);
        for adj in [ones, g] {
            for motif in Motif::ALL {
                for kind in MotifType::ALL {
                    let unweighted = mam(&adj, motif, kind, Weighting::Unweighted);
                    assert_close(&mam(&adj, motif, kind, Weighting::Mean), &unweighted);
                    assert_close(&mam(&adj, motif, kind, Weighting::Product), &unweighted);
                }
            }
        }
    }
}
