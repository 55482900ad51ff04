//! Progress of long work: a bar on a terminal, plain periodic log lines elsewhere (batch and Slurm logs).
//!
//! `-q` hides both; the command-line tool sets that once with [`set_quiet`].
//!
//! The total is often an estimate (the compaction's steps follow from the walls' mean travel per step,
//! and a slowed schedule, a long relaxation or a jam take more): once the work passes it, the bar stays
//! full and says the estimate was passed and the ETA is unknown, and the log lines give the steps done
//! without a percentage, so neither shows more than 100 %. Up to the estimate a log line also gives the
//! time so far and the time left at the rate since the previous line, (Δt / Δdone)·(total − done): a
//! compaction's steps grow dearer as it densifies (at 10⁶ particles from 1.6 to 5 s), so the mean rate
//! since the start would promise too little. A resumed run starts its count at the checkpoint's step
//! ([`Progress::start_at`]), and only the steps this process ran set the rate.

use std::io::IsTerminal;
use std::sync::Mutex;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::time::{Duration, Instant};

use indicatif::{ProgressBar, ProgressStyle};

static QUIET: AtomicBool = AtomicBool::new(false);

/// How often a log line is written when stderr is not a terminal.
const LOG_EVERY: Duration = Duration::from_secs(10);

/// Hides (or shows) progress output created from now on; returns the previous setting.
pub fn set_quiet(quiet: bool) -> bool {
    QUIET.swap(quiet, Ordering::Relaxed)
}

/// Progress over a known number of steps.
pub struct Progress {
    label: String,
    total: u64,
    done: AtomicU64,
    /// Whether the work has passed `total` (the bar then shows the estimate passed).
    passed: AtomicBool,
    bar: Option<ProgressBar>,
    /// When the last log line was written, and at which position (the rate of the next line is since then).
    last_log: Option<Mutex<(Instant, u64)>>,
    start: Instant,
}

impl Progress {
    /// Progress that shows nothing (tests, nested work).
    pub fn hidden() -> Self {
        Progress {
            label: String::new(),
            total: 0,
            done: AtomicU64::new(0),
            passed: AtomicBool::new(false),
            bar: None,
            last_log: None,
            start: Instant::now(),
        }
    }

    /// Progress over `total` steps of the work named `label`.
    pub fn new(label: &str, total: u64) -> Self {
        if QUIET.load(Ordering::Relaxed) {
            return Self::hidden();
        }
        let terminal = std::io::stderr().is_terminal();
        let bar = terminal.then(|| {
            let bar = ProgressBar::new(total);
            bar.set_style(
                ProgressStyle::with_template("{prefix:>12} [{bar:40}] {pos}/{len} {elapsed}<{eta}")
                    .expect("a fixed template")
                    .progress_chars("=> "),
            );
            bar.set_prefix(label.to_string());
            bar
        });
        Progress {
            label: label.to_string(),
            total,
            done: AtomicU64::new(0),
            passed: AtomicBool::new(false),
            bar,
            last_log: (!terminal).then(|| Mutex::new((Instant::now(), 0))),
            start: Instant::now(),
        }
    }

    /// Records `n` more steps done.
    pub fn inc(&self, n: u64) {
        let done = self.done.fetch_add(n, Ordering::Relaxed) + n;
        if let Some(bar) = &self.bar {
            if done > self.total && !self.passed.swap(true, Ordering::Relaxed) {
                bar.set_style(
                    ProgressStyle::with_template(
                        "{prefix:>12} [{bar:40}] {pos} (estimated {len}) {elapsed}, ETA unknown",
                    )
                    .expect("a fixed template")
                    .progress_chars("=> "),
                );
            }
            bar.inc(n);
        } else if let Some(last) = &self.last_log
            && let Ok(mut last) = last.try_lock()
            && last.0.elapsed() >= LOG_EVERY
        {
            let now = Instant::now();
            let per_step = (now - last.0).as_secs_f64() / done.saturating_sub(last.1).max(1) as f64;
            *last = (now, done);
            tracing::info!(
                "{}",
                status_line(
                    &self.label,
                    done,
                    self.total,
                    self.start.elapsed(),
                    per_step
                )
            );
        }
    }

    /// Starts the count at `done` without counting it as work of this process (a run resumed from a
    /// checkpoint): the time left is reckoned from the steps run after it.
    pub fn start_at(&self, done: u64) {
        self.done.store(done, Ordering::Relaxed);
        if let Some(bar) = &self.bar {
            bar.set_position(done);
            bar.reset_eta();
        }
        if let Some(last) = &self.last_log
            && let Ok(mut last) = last.lock()
        {
            *last = (Instant::now(), done);
        }
    }

    /// Sets an absolute position (for work measured in something other than items).
    pub fn set(&self, done: u64) {
        let before = self.done.load(Ordering::Relaxed);
        if done > before {
            self.inc(done - before);
        }
    }

    /// Ends the bar.
    pub fn finish(&self) {
        if let Some(bar) = &self.bar {
            bar.finish_and_clear();
        }
    }
}

/// The log line of `done` steps of an estimated `total` after `elapsed`: a percentage up to the total, with
/// the time so far and the time left at `per_step` seconds a step; the steps and the passed estimate after
/// it.
fn status_line(label: &str, done: u64, total: u64, elapsed: Duration, per_step: f64) -> String {
    if done > total {
        return format!("{label}: {done} steps, past the estimated {total} (ETA unknown)");
    }
    let percent = format!(
        "{label}: {done}/{total} ({:.0} %)",
        100.0 * done as f64 / total.max(1) as f64
    );
    if done == 0 || done == total {
        return percent;
    }
    let left = per_step * (total - done) as f64;
    format!(
        "{percent}, {} so far, about {} left",
        clock(elapsed.as_secs_f64()),
        clock(left)
    )
}

/// A duration for a log line: "42 s", "3 min 05 s", "2 h 07 min".
fn clock(seconds: f64) -> String {
    let s = seconds.round() as u64;
    match s {
        0..60 => format!("{s} s"),
        60..3600 => format!("{} min {:02} s", s / 60, s % 60),
        _ => format!("{} h {:02} min", s / 3600, (s % 3600) / 60),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_log_line_never_passes_100_percent() {
        let t = Duration::from_secs(30);
        assert_eq!(
            status_line("compaction", 0, 395, t, 0.1),
            "compaction: 0/395 (0 %)"
        );
        assert_eq!(
            status_line("compaction", 395, 395, t, 0.1),
            "compaction: 395/395 (100 %)"
        );
        // The run that showed "1291/395 (327 %)".
        assert_eq!(
            status_line("compaction", 1291, 395, t, 0.1),
            "compaction: 1291 steps, past the estimated 395 (ETA unknown)"
        );
        for done in 0..2000 {
            let line = status_line("x", done, 395, t, 0.1);
            if let Some(p) = line
                .split('(')
                .nth(1)
                .and_then(|t| t.split(" %)").next())
                .filter(|_| done <= 395)
            {
                assert!(p.parse::<f64>().unwrap() <= 100.0, "{line}");
            }
        }
    }

    #[test]
    fn the_log_line_gives_the_time_left_at_the_recent_rate() {
        // A quarter done in 30 s, the last steps at 0.3 s each: 90 s left; at 1 s each, 5 min.
        assert_eq!(
            status_line("hydration (h)", 100, 400, Duration::from_secs(30), 0.3),
            "hydration (h): 100/400 (25 %), 30 s so far, about 1 min 30 s left"
        );
        assert_eq!(
            status_line("compaction", 100, 400, Duration::from_secs(30), 1.0),
            "compaction: 100/400 (25 %), 30 s so far, about 5 min 00 s left"
        );
        assert_eq!(clock(59.4), "59 s");
        assert_eq!(clock(3599.0), "59 min 59 s");
        assert_eq!(clock(2.0 * 3600.0 + 7.0 * 60.0 + 20.0), "2 h 07 min");
    }

    #[test]
    fn set_never_moves_the_position_back() {
        let p = Progress::hidden();
        p.set(10);
        p.set(5);
        assert_eq!(p.done.load(Ordering::Relaxed), 10);
    }

    #[test]
    fn a_resumed_count_reckons_its_rate_from_the_steps_run_after_the_checkpoint() {
        let p = Progress::new("compaction", 400);
        p.start_at(200);
        assert_eq!(p.done.load(Ordering::Relaxed), 200);
        if let Some(last) = &p.last_log {
            // The next line's rate is over the steps after 200, not over all 200 + n since the start.
            assert_eq!(last.lock().unwrap().1, 200);
        }
        p.inc(1);
        assert_eq!(p.done.load(Ordering::Relaxed), 201);
    }
}
