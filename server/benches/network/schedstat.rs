//! The scheduler's account of a process's threads (`/proc/PID/task/*/schedstat`): time on a
//! CPU, and time runnable but waiting for one, which on a shared machine tells a run that
//! did more work from one that got less of the machine.

use std::collections::HashMap;

/// Per thread: nanoseconds on a CPU and waiting for one. A thread that ends takes its share
/// with it; the runtime's, Zenoh's and the committer's threads live through a run.
pub struct Schedstat {
    by_thread: HashMap<String, (u64, u64)>,
}

/// What the threads spent between two readings.
pub struct Spent {
    pub cpu_ns: u64,
    pub waiting_ns: u64,
}

impl Schedstat {
    /// `process` is a pid, or "self".
    pub fn of(process: &str) -> anyhow::Result<Schedstat> {
        let mut by_thread = HashMap::new();
        for task in std::fs::read_dir(format!("/proc/{process}/task"))? {
            let task = task?;
            // A thread may end between listing and reading.
            let Ok(line) = std::fs::read_to_string(task.path().join("schedstat")) else {
                continue;
            };
            let mut fields = line.split_whitespace().map(str::parse::<u64>);
            if let (Some(Ok(cpu)), Some(Ok(waiting))) = (fields.next(), fields.next()) {
                let id = task.file_name().to_string_lossy().into_owned();
                by_thread.insert(id, (cpu, waiting));
            }
        }
        Ok(Schedstat { by_thread })
    }

    pub fn since(&self, before: &Schedstat) -> Spent {
        let mut spent = Spent {
            cpu_ns: 0,
            waiting_ns: 0,
        };
        for (id, (cpu, waiting)) in &self.by_thread {
            let (cpu0, waiting0) = before.by_thread.get(id).copied().unwrap_or_default();
            spent.cpu_ns += cpu.saturating_sub(cpu0);
            spent.waiting_ns += waiting.saturating_sub(waiting0);
        }
        spent
    }
}
