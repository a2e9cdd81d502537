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

    /// Reads a CSV of a resumed run up to its first `rows` rows (later rows were written
    /// after the checkpoint), checking it has them and, with `header`, that header. Nothing
    /// is written until [`CsvPrefix::reopen`].
    pub fn read_prefix(
        path: &Path,
        header: Option<&[&str]>,
        rows: u64,
    ) -> anyhow::Result<CsvPrefix> {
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
        let columns = head.split(',').count();
        let mut body = head;
        for line in &kept {
            body.push('\n');
            body.push_str(line);
        }
        body.push('\n');
        Ok(CsvPrefix {
            path: path.to_path_buf(),
            body,
            columns,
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

/// The part of a CSV a checkpoint covers, read and checked.
pub struct CsvPrefix {
    path: std::path::PathBuf,
    body: String,
    columns: usize,
    rows: u64,
}

impl CsvPrefix {
    /// Cuts the file back to this prefix and opens it for appending.
    pub fn reopen(self) -> anyhow::Result<Csv> {
        let tmp = self.path.with_extension("csv.tmp");
        std::fs::write(&tmp, &self.body)?;
        std::fs::rename(&tmp, &self.path)
            .with_context(|| format!("rewriting {}", self.path.display()))?;
        let f = std::fs::OpenOptions::new().append(true).open(&self.path)?;
        Ok(Csv {
            out: BufWriter::new(f),
            columns: self.columns,
            rows: self.rows,
        })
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
