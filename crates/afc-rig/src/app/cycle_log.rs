//! The per-cycle log of `afc-rig run`: a bounded channel to a writer
//! thread, so the real-time loop (crate `rig-loop`) never waits on the disk. The writer turns
//! each [`CycleRecord`] into the run-log schema's `Record<RigChannels>`
//! (crate `run-log`: the same record `cargo xtask sim` writes, with the rig's
//! raw channels instead of a truth it cannot know) and writes it as CSV
//! and/or MCAP.

use std::io::{BufWriter, Write};
use std::path::Path;
use std::sync::mpsc::{Receiver, SyncSender, TrySendError, sync_channel};

use run_log::{CsvLog, LogError, McapLog, Record, RigChannels};

use rig_loop::runner::CycleRecord;

/// The log's `# key = value` lines (and the MCAP file's `run` metadata).
pub use run_log::Meta as LogMeta;

/// The per-cycle log: a bounded channel to a writer thread, so the loop
/// never blocks on the disk; records that do not fit are counted, not waited for.
#[derive(Debug)]
pub struct CycleLog {
    tx: Option<SyncSender<CycleRecord>>,
    thread: Option<std::thread::JoinHandle<Result<u64, LogError>>>,
    dropped: u64,
}

/// One period in the run-log schema (on the writer thread: it allocates).
pub fn rig_record(r: &CycleRecord) -> Record<RigChannels> {
    let tick = &r.reading.tick;
    let supply = r.reading.raw.supply_pa;
    let ext = RigChannels {
        lvdt_v: r.reading.raw.lvdt_v,
        hall_a: r.reading.raw.hall_a,
        supply_bar: core::array::from_fn(|i| supply.map(|p| p[i] * 1e-5)),
        tick: tick.index,
        t_loop_s: tick.t_s,
        state: r.phase.state().to_string(),
        phase: r.phase.code(),
        late_us: tick.late_s * 1e6,
        missed: u64::from(tick.missed),
        fk_residual_mm: r.reading.fk_residual_m.unwrap_or(f64::NAN) * 1e3,
        trip: r.trip.map(|t| t.to_string()),
    };
    let e = &r.reading.estimate;
    Record::from_period(r.t_scenario_s, &r.reference, e, &r.output, ext)
}

/// The writer thread's files.
struct Writers {
    csv: Option<CsvLog<std::fs::File, RigChannels>>,
    mcap: Option<McapLog<BufWriter<std::fs::File>, RigChannels>>,
}

impl Writers {
    fn write(&mut self, r: &Record<RigChannels>) -> Result<(), LogError> {
        if let Some(w) = &mut self.csv {
            w.write(r)?;
        }
        if let Some(w) = &mut self.mcap {
            w.write(r)?;
        }
        Ok(())
    }

    fn finish(self) -> Result<(), LogError> {
        if let Some(w) = self.csv {
            w.finish()?;
        }
        if let Some(w) = self.mcap {
            w.finish()?.flush().map_err(|source| LogError::Io {
                path: "<mcap>".into(),
                source,
            })?;
        }
        Ok(())
    }
}

impl CycleLog {
    /// Start the writer thread on a CSV file at `csv` and/or an MCAP file at
    /// `mcap` (neither: records are discarded). The thread first runs
    /// `on_start`: on the rig, leaving real-time scheduling and the loop's
    /// CPU (it is spawned by the real-time thread and would inherit both).
    pub fn start(
        csv: Option<&Path>,
        mcap: Option<&Path>,
        meta: &LogMeta,
        on_start: impl FnOnce() + Send + 'static,
    ) -> Result<CycleLog, LogError> {
        if csv.is_none() && mcap.is_none() {
            return Ok(CycleLog {
                tx: None,
                thread: None,
                dropped: 0,
            });
        }
        let mut w = Writers {
            csv: csv.map(|p| CsvLog::create(p, meta)).transpose()?,
            mcap: mcap.map(|p| McapLog::create(p, meta)).transpose()?,
        };
        // 2 s of records at 1 kHz: the writer has slack for a slow disk.
        let (tx, rx): (SyncSender<CycleRecord>, Receiver<CycleRecord>) = sync_channel(2048);
        let thread = std::thread::Builder::new()
            .name("afc-rig-log".into())
            .spawn(move || {
                on_start();
                let mut n = 0u64;
                let written = rx
                    .iter()
                    .try_for_each(|r| {
                        w.write(&rig_record(&r))?;
                        n += 1;
                        Ok(())
                    })
                    .and_then(|()| w.finish());
                if let Err(e) = &written {
                    // Said at once (the loop learns it at its next record).
                    let e = super::common::source_chain(e);
                    tracing::warn!(%e, records = n, "WARNING: the run log cannot be written");
                }
                written.map(|()| n)
            })
            .map_err(|source| LogError::Io {
                path: "<log writer thread>".into(),
                source,
            })?;
        Ok(CycleLog {
            tx: Some(tx),
            thread: Some(thread),
            dropped: 0,
        })
    }

    /// Hand a record over without blocking; false when the writer has
    /// stopped (it could not write: the records are lost from here on).
    pub fn push(&mut self, r: &CycleRecord) -> bool {
        let Some(tx) = &self.tx else {
            return true;
        };
        match tx.try_send(*r) {
            Ok(()) => true,
            Err(TrySendError::Full(_)) => {
                self.dropped += 1;
                true
            }
            Err(TrySendError::Disconnected(_)) => {
                self.dropped += 1;
                false
            }
        }
    }

    /// Close the log; returns (records written, records dropped).
    pub fn finish(mut self) -> Result<(u64, u64), LogError> {
        drop(self.tx.take());
        let n = match self.thread.take() {
            Some(t) => t.join().map_err(|_| LogError::Io {
                path: "<log writer thread>".into(),
                source: std::io::Error::other("the log writer thread panicked"),
            })??,
            None => 0,
        };
        Ok((n, self.dropped))
    }
}
