//! One simulated plant per axis, all on one client session, each timing every round trip.

use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use anyhow::{bail, Context};
use ilc_core::plant::{OutputNoise, SimulatedPlant, TransferFunction, TrialMode};
use ilc_link::Link;
use ilc_proto::{InputRequest, Message, NextInput, TrialReport};

/// Output noise of every plant, as in the paper's study.
const NOISE: f64 = 0.05;

/// Runs `trials` trials on every axis at once, as fast as the server answers. Returns, per
/// axis in order, the round trip (report sent → next input held) of each trial; `done`
/// counts the trials answered so far, for the sampler.
pub async fn drive(
    link: &Arc<Link>,
    axes: &[String],
    n: usize,
    trials: u64,
    done: &Arc<AtomicU64>,
) -> anyhow::Result<Vec<Vec<Duration>>> {
    let mut plants = Vec::with_capacity(axes.len());
    for (i, axis) in axes.iter().enumerate() {
        let plant = Plant::new(link.clone(), axis.clone(), i as u64, n)?;
        plants.push(tokio::spawn(plant.run(trials, done.clone())));
    }
    let mut round_trips = Vec::with_capacity(plants.len());
    for plant in plants {
        round_trips.push(plant.await??);
    }
    Ok(round_trips)
}

struct Plant {
    link: Arc<Link>,
    axis: String,
    key: String,
    sim: SimulatedPlant,
}

impl Plant {
    /// The linear motor in periodic steady state, with noise seeded per axis.
    fn new(link: Arc<Link>, axis: String, seed: u64, n: usize) -> anyhow::Result<Plant> {
        let noise = OutputNoise::new(NOISE, seed);
        let sim = SimulatedPlant::new(
            TransferFunction::linear_motor(),
            TrialMode::Periodic,
            noise,
            n,
        )?;
        let key = link.keys().trial(&axis);
        Ok(Plant {
            link,
            axis,
            key,
            sim,
        })
    }

    async fn run(self, trials: u64, done: Arc<AtomicU64>) -> anyhow::Result<Vec<Duration>> {
        let request = InputRequest {
            axis: self.axis.clone(),
            task: None,
        };
        let mut input = self.next(request.into()).await?;
        let mut round_trips = Vec::with_capacity(trials as usize);
        for _ in 0..trials {
            let trial = self.sim.run(input.iteration, &input.u)?;
            let report = TrialReport {
                axis: self.axis.clone(),
                iteration: input.iteration,
                y: trial.y,
                y_clean: Some(trial.y_clean),
                drive: None,
                task: None,
            };
            let sent = Instant::now();
            let reply = self.next(report.into()).await?;
            round_trips.push(sent.elapsed());
            // Anything else is a trial lost or learned twice: the soak's run is void.
            if reply.iteration != input.iteration + 1 {
                bail!(
                    "axis {}: trial {} answered with the input of trial {}",
                    self.axis,
                    input.iteration,
                    reply.iteration
                );
            }
            input = reply;
            done.fetch_add(1, Ordering::Relaxed);
        }
        Ok(round_trips)
    }

    async fn next(&self, msg: Message) -> anyhow::Result<NextInput> {
        let reply = self
            .link
            .request(&self.key, &msg)
            .await
            .with_context(|| format!("axis {}", self.axis))?;
        match reply {
            Message::NextInput(next) => Ok(next),
            other => bail!(
                "axis {}: expected NextInput, got {}",
                self.axis,
                other.name()
            ),
        }
    }
}
