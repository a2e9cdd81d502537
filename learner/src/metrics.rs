//! CSV metrics of a run: one row per episode, per update (the gradient steps after one
//! episode end, averaged), per evaluation.

use anyhow::Context;
use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::Path;

/// A CSV file with a fixed header.
pub struct Csv {
    out: BufWriter<File>,
    columns: usize,
    rows: u64,
}

impl Csv {
    pub fn create(path: &Path, header: &[&str]) -> anyhow::Result<Self> {
        let f = File::create(path).with_context(|| format!("creating {}", path.display()))?;
        let mut out = BufWriter::new(f);
        writeln!(out, "{}", header.join(","))?;
        Ok(Self {
            out,
            columns: header.len(),
            rows: 0,
        })
    }

    /// Reopens a CSV of a resumed run for appending, keeping its header and first `rows`
    /// rows (later rows were written after the checkpoint and are dropped). With `header`,
    /// the file's header must be that one.
    pub fn reopen(path: &Path, header: Option<&[&str]>, rows: u64) -> anyhow::Result<Self> {
        let text =
            std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
        let mut lines = text.lines();
        let head = lines.next().unwrap_or_default().to_string();
        if let Some(h) = header {
            anyhow::ensure!(
                head == h.join(","),
                "{}: header `{head}` differs from this run's `{}`",
                path.display(),
                h.join(",")
            );
        }
        let kept: Vec<&str> = lines.take(rows as usize).collect();
        anyhow::ensure!(
            kept.len() as u64 == rows,
            "{}: {} rows, the checkpoint needs {rows}",
            path.display(),
            kept.len()
        );
        let tmp = path.with_extension("csv.tmp");
        let mut body = head.clone();
        for line in &kept {
            body.push('\n');
            body.push_str(line);
        }
        body.push('\n');
        std::fs::write(&tmp, body)?;
        std::fs::rename(&tmp, path).with_context(|| format!("rewriting {}", path.display()))?;
        let f = std::fs::OpenOptions::new().append(true).open(path)?;
        Ok(Self {
            out: BufWriter::new(f),
            columns: head.split(',').count(),
            rows,
        })
    }

    /// Data rows written (the header not counted).
    pub fn rows(&self) -> u64 {
        self.rows
    }

    /// Appends one row (as many values as header columns).
    pub fn row(&mut self, values: &[String]) -> anyhow::Result<()> {
        anyhow::ensure!(
            values.len() == self.columns,
            "CSV row of {} values for {} columns",
            values.len(),
            self.columns
        );
        writeln!(self.out, "{}", values.join(","))?;
        self.rows += 1;
        Ok(())
    }

    pub fn flush(&mut self) -> anyhow::Result<()> {
        Ok(self.out.flush()?)
    }
}

/// Running means of named scalars over one update block.
#[derive(Default)]
pub struct Means {
    names: Vec<&'static str>,
    sums: Vec<f64>,
    n: u32,
}

impl Means {
    pub fn add(&mut self, stats: &[(&'static str, f64)]) {
        if self.names.is_empty() {
            self.names = stats.iter().map(|(k, _)| *k).collect();
            self.sums = vec![0.0; stats.len()];
        }
        for (sum, (_, v)) in self.sums.iter_mut().zip(stats) {
            *sum += v;
        }
        self.n += 1;
    }

    pub fn names(&self) -> &[&'static str] {
        &self.names
    }

    pub fn count(&self) -> u32 {
        self.n
    }

    /// The means, and resets.
    pub fn take(&mut self) -> Vec<f64> {
        let n = self.n.max(1) as f64;
        let out = self.sums.iter().map(|s| s / n).collect();
        self.sums.iter_mut().for_each(|s| *s = 0.0);
        self.n = 0;
        out
    }
}
