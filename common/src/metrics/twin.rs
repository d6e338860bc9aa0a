//! The one rule by which a distributed run is judged against its offline twin, and its
//! tolerance.

use serde::{Deserialize, Serialize};

/// Largest distance from its offline twin accepted for a real-time distributed run in which
/// some samples arrived after their due tick, m (`teleop run` and the tests judge by it). With
/// none late, a real-time run must equal its twin bit for bit. Late samples come from the
/// VM's stalls (up to 135 ms seen under a run's load) where the delay is shorter than the
/// stall: measured up to 0.095 mm with 387 late samples, 0 with none. A one-tick slip of every
/// master-to-slave sample moves the paper run by 0.23 mm, so this still catches it.
pub const REAL_TIME_TOLERANCE_M: f64 = 1.5e-4;

/// What a distributed run's comparison with its offline twin found: the figures
/// [`judge_twin`] decides on.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TwinFigures {
    /// The run completed (every program finished every tick).
    pub completed: bool,
    /// Virtual time (lockstep): no sample can be late, so the run must be identical.
    pub lockstep: bool,
    /// Samples used a tick or more late (real time), both directions.
    pub late_samples: u64,
    /// Logged rows that differ from the twin's in any column, bit for bit.
    pub rows_differing: u64,
    /// Samples whose fate or due time differs from the twin's model.
    pub channel_differing: u64,
    /// Largest distance between the run's and the twin's positions (either arm), m.
    pub max_deviation_m: f64,
    /// An arm is outside the program (`plant = "ros2"`): the twin is the model of it.
    pub external_plant: bool,
}

/// How a distributed run stands against its offline twin.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum TwinVerdict {
    /// Every row bit for bit, every sample's fate.
    Identical,
    /// Real time with late samples: every sample's fate equal and the positions within
    /// [`REAL_TIME_TOLERANCE_M`].
    WithinTolerance,
    /// An arm is outside the program (`plant = "ros2"`), so the twin is the model of it: the
    /// channel equal, the deviation from the model reported, not judged (the test of the
    /// outside loop judges it against its measured tolerance).
    ExternalPlant,
    /// None of these (the reason says why).
    Outside,
}

/// The one rule by which a distributed run is judged against its offline twin (`teleop run`,
/// `teleop run --pairs`, `teleop collect` and the tests all call it): it must complete; its
/// channel must have decided every sample as the model does (fates depend on no timing); a
/// lockstep run, or a real-time run with no late sample, must be identical bit for bit; a
/// real-time run with late samples must stay within [`REAL_TIME_TOLERANCE_M`]. `Err` says why
/// not.
pub fn judge_twin(f: &TwinFigures) -> Result<TwinVerdict, String> {
    if !f.completed {
        return Err("the run did not complete".into());
    }
    if f.channel_differing > 0 {
        return Err(format!(
            "{} samples' fates differ from the channel model's",
            f.channel_differing
        ));
    }
    if f.external_plant {
        return Ok(TwinVerdict::ExternalPlant);
    }
    if f.rows_differing == 0 {
        return Ok(TwinVerdict::Identical);
    }
    if f.lockstep || f.late_samples == 0 {
        return Err(format!(
            "{} rows differ although no sample was late{}",
            f.rows_differing,
            if f.lockstep { " (lockstep)" } else { "" }
        ));
    }
    if f.max_deviation_m <= REAL_TIME_TOLERANCE_M {
        Ok(TwinVerdict::WithinTolerance)
    } else {
        Err(format!(
            "{} late samples moved the run {:.4} mm from its twin, beyond {:.4} mm",
            f.late_samples,
            f.max_deviation_m * 1e3,
            REAL_TIME_TOLERANCE_M * 1e3
        ))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_twin_verdict_takes_each_way_a_run_can_depart_from_its_twin() {
        let same = TwinFigures {
            completed: true,
            lockstep: false,
            late_samples: 0,
            rows_differing: 0,
            channel_differing: 0,
            max_deviation_m: 0.0,
            external_plant: false,
        };
        let tol = REAL_TIME_TOLERANCE_M;
        let cases: [(&str, TwinFigures, Result<TwinVerdict, ()>); 10] = [
            ("identical", same, Ok(TwinVerdict::Identical)),
            (
                "lockstep identical",
                TwinFigures {
                    lockstep: true,
                    ..same
                },
                Ok(TwinVerdict::Identical),
            ),
            (
                "incomplete",
                TwinFigures {
                    completed: false,
                    ..same
                },
                Err(()),
            ),
            (
                "a fate differs",
                TwinFigures {
                    channel_differing: 1,
                    ..same
                },
                Err(()),
            ),
            (
                "rows differ with none late",
                TwinFigures {
                    rows_differing: 1,
                    max_deviation_m: 1e-9,
                    ..same
                },
                Err(()),
            ),
            (
                "rows differ in lockstep",
                TwinFigures {
                    lockstep: true,
                    late_samples: 3,
                    rows_differing: 1,
                    max_deviation_m: 1e-9,
                    ..same
                },
                Err(()),
            ),
            (
                "late, within",
                TwinFigures {
                    late_samples: 3,
                    rows_differing: 9,
                    max_deviation_m: tol,
                    ..same
                },
                Ok(TwinVerdict::WithinTolerance),
            ),
            (
                "an outside arm, far from its model",
                TwinFigures {
                    rows_differing: 9,
                    max_deviation_m: 0.01,
                    external_plant: true,
                    ..same
                },
                Ok(TwinVerdict::ExternalPlant),
            ),
            (
                "an outside arm, incomplete",
                TwinFigures {
                    completed: false,
                    external_plant: true,
                    ..same
                },
                Err(()),
            ),
            (
                "late, beyond",
                TwinFigures {
                    late_samples: 3,
                    rows_differing: 9,
                    max_deviation_m: tol * 1.01,
                    ..same
                },
                Err(()),
            ),
        ];
        for (name, f, want) in cases {
            assert_eq!(judge_twin(&f).map_err(|_| ()), want, "{name}");
        }
    }
}
