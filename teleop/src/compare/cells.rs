//! The cells of the matrix and their rows of `compare.csv`: one offline sampled run each (the
//! model the distributed run equals), its figures taken from the run's own `summary.json`
//! figures ([`RunMetrics`]); the run's rows are dropped as soon as its row is made.

use common::compare::{law_name, Gains, Link};
use common::metrics::MetricsStream;
use common::metrics::RunMetrics;
use common::scenario::{LawName, Scenario};
use common::sim::{simulate_into, DelayModel, Sink};
use serde::{Deserialize, Serialize};
use std::time::Instant;

/// One cell of the matrix, its scenario built and validated.
#[derive(Debug, Clone)]
pub struct Cell {
    /// The law.
    pub law: LawName,
    /// The link's name (file stem, `lab`).
    pub link: String,
    /// The task's name.
    pub task: String,
    /// The channel's seed.
    pub seed: u64,
    /// Its scenario.
    pub scenario: Scenario,
}

impl Cell {
    /// Build the cell `law/link/task/seed` with `gains` and the user's `sets`.
    pub fn new(
        law: LawName,
        link: &Link,
        task: (&str, &str),
        seed: u64,
        gains: Gains,
        sets: &[String],
    ) -> Result<Cell, common::scenario::ScenarioError> {
        let mut scenario = link.scenario(task.1, law, seed, gains, sets)?;
        scenario.name = format!("{}-{}-{}-{}", law_name(law), link.name, task.0, seed);
        scenario.raw.run.name = Some(scenario.name.clone());
        Ok(Cell {
            law,
            link: link.name.clone(),
            task: task.0.to_string(),
            seed,
            scenario,
        })
    }

    /// `LAW/LINK/TASK/SEED`, as `--cell` takes it.
    pub fn id(&self) -> String {
        format!(
            "{}/{}/{}/{}",
            law_name(self.law),
            self.link,
            self.task,
            self.seed
        )
    }

    /// Run it and make its row. Nothing of the run is kept but its figures: each row goes
    /// into the figures as it is made (the same `MetricsStream` as `teleop sim`'s).
    pub fn run(&self) -> Row {
        let started = Instant::now();
        let mut figures = Figures(MetricsStream::new(&self.scenario));
        let end = simulate_into(&self.scenario, DelayModel::Sampled, &mut figures);
        let metrics = end.map(|end| figures.0.finish(end.contact, end.ports));
        let wall_ms = started.elapsed().as_secs_f64() * 1e3;
        Row::new(self, metrics.ok().as_ref(), wall_ms)
    }
}

/// The sink of a cell: its rows into its figures, the rest dropped.
struct Figures(MetricsStream);

impl Sink for Figures {
    fn row(&mut self, row: &common::sim::TrajectoryRow) {
        self.0.push(row);
    }
}

/// One row of `compare.csv` (long format). A figure that does not apply is empty, not 0:
/// contact figures outside the `contact` task, the drift against a wall, the settling time of
/// a run that never comes to rest, every figure of a run that did not stay finite.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Row {
    /// The law.
    pub law: String,
    /// The link.
    pub link: String,
    /// The task.
    pub task: String,
    /// The channel's seed.
    pub seed: u64,
    /// `Km`, N/m.
    pub k_m: f64,
    /// `Bm`, N s/m.
    pub b_m: f64,
    /// `Ks`, N/m.
    pub k_s: f64,
    /// `Bs`, N s/m.
    pub b_s: f64,
    /// At rest or settling after the input (`summary.json` `stability.motion`).
    pub stable: bool,
    /// What the arms do after the input: `at-rest`, `settling`, `sustained`, `growing` or
    /// `too-short` (`common::metrics::motion`).
    pub motion: String,
    /// The speed envelope's decay rate after the input, 1/s (negative: growing).
    pub decay_rate_1_s: Option<f64>,
    /// A sustained oscillation's amplitude, m.
    pub amplitude_m: Option<f64>,
    /// A sustained oscillation's period, s.
    pub period_s: Option<f64>,
    /// RMS of `|x_m - x_s|`, m.
    pub rms_tracking_m: Option<f64>,
    /// `|x_m - x_s|` at the end, m.
    pub final_error_m: Option<f64>,
    /// Largest `|x_m - x_s|`, m.
    pub max_error_m: Option<f64>,
    /// `|mean of x_m - x_s|` over the last second, m (free space).
    pub drift_m: Option<f64>,
    /// RMS of `|F_m(t) - F_e(t - Ts(t))|`, N (contact).
    pub force_rms_n: Option<f64>,
    /// The master's RMS speed over the input, m/s (how freely the hand moves it: what
    /// `--tune` bounds from below).
    pub input_speed_m_s: Option<f64>,
    /// Largest `|F_e|`, N (contact).
    pub peak_contact_force_n: Option<f64>,
    /// Deepest penetration into the wall, m (contact).
    pub penetration_m: Option<f64>,
    /// The stiffness the operator feels, N/m (contact).
    pub displayed_stiffness_n_m: Option<f64>,
    /// The most negative energy any port observed or the channel stored, J.
    pub passivity_min_j: Option<f64>,
    /// From the last input to both arms at rest, s.
    pub settle_s: Option<f64>,
    /// The cell's wall time, ms: the only figure that differs between runs, so it is not in
    /// `compare.csv` (which is byte for byte the same however the matrix was run, sharded or
    /// not) but in `timing.csv`.
    #[serde(skip)]
    pub wall_ms: f64,
}

impl Row {
    /// The row of `cell` with its figures (`None`: the run did not stay finite).
    pub fn new(cell: &Cell, m: Option<&RunMetrics>, wall_ms: f64) -> Row {
        let sc = &cell.scenario;
        let contact = m.filter(|m| m.contact.walls > 0).map(|m| &m.contact);
        // A run that did not stay finite has no figures: it grew without bound.
        let motion = m.and_then(|m| m.stability.motion.as_ref());
        Row {
            law: law_name(cell.law).to_string(),
            link: cell.link.clone(),
            task: cell.task.clone(),
            seed: cell.seed,
            k_m: sc.master.controller.k,
            b_m: sc.master.controller.b,
            k_s: sc.slave.controller.k,
            b_s: sc.slave.controller.b,
            stable: motion.is_some_and(|m| m.class.is_stable()),
            motion: motion
                .map_or(common::metrics::motion::MotionClass::Growing, |m| m.class)
                .name()
                .to_string(),
            decay_rate_1_s: motion.and_then(|m| m.decay_rate_1_s),
            amplitude_m: motion.and_then(|m| m.amplitude_m),
            period_s: motion.and_then(|m| m.period_s),
            rms_tracking_m: m.map(|m| m.tracking.rms_m),
            final_error_m: m.map(|m| norm(m.tracking.final_m)),
            max_error_m: m.map(|m| m.tracking.max_m),
            drift_m: m.and_then(|m| m.task.drift_m),
            force_rms_n: contact.map(|c| c.force_tracking_rms_n),
            input_speed_m_s: m.and_then(|m| m.task.input_speed_rms_m_s),
            peak_contact_force_n: contact.map(|c| c.stats.peak_force_n),
            penetration_m: contact.map(|c| c.stats.max_penetration_m),
            displayed_stiffness_n_m: m.and_then(|m| m.task.displayed_stiffness_n_m),
            passivity_min_j: m.and_then(|m| m.passivity.as_ref()).map(|p| {
                [
                    p.master.observed_min_j,
                    p.slave.observed_min_j,
                    p.channel.master_to_slave.stored_min_j,
                    p.channel.slave_to_master.stored_min_j,
                ]
                .into_iter()
                .fold(f64::INFINITY, f64::min)
            }),
            settle_s: m.and_then(|m| m.task.settle_s),
            wall_ms,
        }
    }

    /// The row without its wall time: what two runs of the same cell must agree on.
    pub fn figures(&self) -> Row {
        Row {
            wall_ms: 0.0,
            ..self.clone()
        }
    }
}

fn norm(v: [f64; 2]) -> f64 {
    v[0].hypot(v[1])
}
