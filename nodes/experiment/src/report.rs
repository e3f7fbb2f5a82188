//! Writing an experiment's outputs: `episodes.jsonl`, `summary.json`, `summary.md` and
//! the figures.

use std::io::Write;
use std::path::{Path, PathBuf};

use crate::figures::{draw_all, FigureError};
use crate::grid::Method;
use crate::record::EpisodeRecord;
use crate::summary::summarize;

/// Why the report could not be written.
#[derive(Debug, thiserror::Error)]
pub enum ReportError {
    /// A file could not be written.
    #[error("writing {}: {source}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// What went wrong.
        source: std::io::Error,
    },
    /// The summary did not serialize.
    #[error("summary: {0}")]
    Json(#[from] serde_json::Error),
    /// A figure could not be drawn.
    #[error(transparent)]
    Figure(#[from] FigureError),
}

/// Appends one record as a JSON line.
pub fn append_jsonl(file: &mut impl Write, record: &EpisodeRecord) -> std::io::Result<()> {
    serde_json::to_writer(&mut *file, record)?;
    file.write_all(b"\n")?;
    file.flush()
}

/// Writes the whole report for `records` into `dir`; returns the files written.
pub fn write_report(
    dir: &Path,
    methods: &[Method],
    records: &[EpisodeRecord],
) -> Result<Vec<PathBuf>, ReportError> {
    let io = |what: &Path, source: std::io::Error| ReportError::Io {
        path: what.to_path_buf(),
        source,
    };
    let jsonl = dir.join("episodes.jsonl");
    let mut file = std::fs::File::create(&jsonl).map_err(|e| io(&jsonl, e))?;
    for r in records {
        append_jsonl(&mut file, r).map_err(|e| io(&jsonl, e))?;
    }
    let summary = summarize(methods, records);
    let json = dir.join("summary.json");
    let text = serde_json::to_string_pretty(&summary)?;
    std::fs::write(&json, text).map_err(|e| io(&json, e))?;
    let md = dir.join("summary.md");
    std::fs::write(&md, summary.markdown()).map_err(|e| io(&md, e))?;
    let mut files = vec![jsonl, json, md];
    files.extend(draw_all(&summary, dir)?.into_iter().map(PathBuf::from));
    Ok(files)
}
